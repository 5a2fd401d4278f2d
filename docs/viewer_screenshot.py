"""Redraw docs/images/viewer.png: `potentia view` on the default hair scene, in headless Chromium.

.venv/bin/potentia run hair --out out --no-preview --force
.venv/bin/python docs/viewer_screenshot.py out/hair.h5
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "viz"))
from browser import chromium_driver  # noqa: E402
from selenium.webdriver.common.by import By  # noqa: E402

from potentia.viz.viewer import TrajectoryViewer  # noqa: E402


def main(path: str, out: str = "docs/images/viewer.png") -> None:
    with TrajectoryViewer(path) as viewer:
        viewer.show(viewer.n_frames // 2)
        driver = chromium_driver()
        try:
            driver.get(viewer.url)
            deadline = time.monotonic() + 60
            while "frame" not in driver.find_element(By.TAG_NAME, "body").text and time.monotonic() < deadline:
                time.sleep(0.5)
            for button in driver.find_elements(By.CSS_SELECTOR, ".mantine-Notification-closeButton"):
                button.click()  # the "software WebGL" notice of a headless browser
            time.sleep(3)
            driver.save_screenshot(out)
        finally:
            driver.quit()
    print(f"wrote {out}")


if __name__ == "__main__":
    main(*sys.argv[1:])
