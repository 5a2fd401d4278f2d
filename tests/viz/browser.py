"""Headless Chromium for the browser tests, installed from Debian's packages where it is missing."""

from __future__ import annotations

import os
import shutil
import subprocess
import tempfile

import pytest

PACKAGES = ("chromium", "chromium-driver")
FLAGS = (
    "--headless", "--no-sandbox", "--disable-gpu", "--no-first-run", "--disable-background-networking",
    "--disable-component-update", "--disable-sync",
    "--enable-unsafe-swiftshader", "--use-angle=swiftshader",  # WebGL in software: viser draws with three.js
    "--window-size=1280,800",
)  # fmt: skip


def _found():
    return shutil.which("chromium"), shutil.which("chromedriver")


def install_chromium() -> tuple[str, str]:
    """Paths of chromium and chromedriver, installing the Debian packages if needed (as root or with sudo -n)."""
    if all(_found()):
        return _found()
    prefix = [] if os.geteuid() == 0 else (["sudo", "-n"] if shutil.which("sudo") else None)
    if prefix is None or not shutil.which("apt-get"):
        pytest.skip("headless Chromium is not installed and cannot be: no apt-get, or not root and no sudo")
    env = {**os.environ, "DEBIAN_FRONTEND": "noninteractive"}
    log = []
    for cmd in (["apt-get", "update"], ["apt-get", "install", "-y", "--no-install-recommends", *PACKAGES]):
        run = subprocess.run(prefix + cmd, env=env, capture_output=True, text=True, timeout=900)
        log.append(run.stderr[-400:])
        if run.returncode != 0:
            break
    if not all(_found()):
        pytest.skip(
            "could not install headless Chromium (apt-get install chromium chromium-driver): " + " | ".join(log)
        )
    return _found()


def chromium_driver():
    """A Selenium WebDriver on headless Chromium with a fresh profile; quit() it when done."""
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    browser, driver = install_chromium()
    options = webdriver.ChromeOptions()
    options.binary_location = browser
    for flag in (*FLAGS, f"--user-data-dir={tempfile.mkdtemp(prefix='potentia-chromium-')}"):
        options.add_argument(flag)
    return webdriver.Chrome(options=options, service=Service(driver))
