"""pytest in docs/: the examples of the pages (``>>>`` blocks of ``*.rst``, ``--doctest-glob``) run as tests.

The Python files here are not test modules: conf.py is Sphinx's configuration, the gallery's scripts
run when sphinx-gallery builds them (``make docs``), the extension in _ext has tests of its own
(tests/docs) and the screenshot script needs a browser. Pages written by a build (the gallery's, the
API reference's generated stubs, _build) are not collected either.
"""

collect_ignore_glob = ["conf.py", "examples/*", "auto_examples/*", "_build/*", "_ext/*", "api/generated/*",
                       "viewer_screenshot.py", "sg_execution_times.rst"]  # fmt: skip
