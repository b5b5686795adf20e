"""A headless Chromium for the leaderboard page: the page's test and ``python -m leaderboard build --screenshot``.

The browser is the system's Chromium and its driver (Debian: ``apt-get install chromium chromium-driver``;
``.ci/run`` installs both on a fresh machine), driven by Selenium 4 (the ``dev`` extra). Both paths are given to
Selenium explicitly, so its selenium-manager never looks for, or downloads, a browser or a driver. Other
installations are found through ``LEADERBOARD_CHROMIUM`` and ``LEADERBOARD_CHROMEDRIVER``.

``chromium()`` opens the browser with the console log recorded (``goog:loggingPrefs``: browser, ALL);
``open_page`` loads a file and waits for its images; ``page_problems`` lists what a reader would see broken
(an image that did not load, an error in the console); ``save_screenshot`` writes the whole page as one PNG.
"""

from __future__ import annotations

import contextlib
import os
import shutil
from pathlib import Path
from typing import Iterator

from moiim.run.storage import write_bytes_atomic

APT_PACKAGES = ("chromium", "chromium-driver")
"""The Debian packages that hold the browser and its driver."""


def chromium_paths() -> tuple[str, str] | None:
    """``(browser, driver)`` executables, or ``None`` when either is missing."""
    browser = os.environ.get("LEADERBOARD_CHROMIUM") or next(
        filter(None, (shutil.which(name) for name in ("chromium", "chromium-browser"))), None)
    driver = os.environ.get("LEADERBOARD_CHROMEDRIVER") or shutil.which("chromedriver")
    if not browser or not driver:
        return None
    return browser, driver


def missing_reason() -> str | None:
    """Why the browser cannot start here (``None`` when it can): the packages to install."""
    if chromium_paths() is None:
        return (f"needs Chromium and its driver: apt-get install -y {' '.join(APT_PACKAGES)} "
                "(or set LEADERBOARD_CHROMIUM and LEADERBOARD_CHROMEDRIVER)")
    try:
        import selenium  # noqa: F401
    except ImportError:
        return "needs selenium: pip install -e '.[dev]'"
    return None


@contextlib.contextmanager
def chromium(width: int = 1280, height: int = 900) -> Iterator["object"]:
    """A headless Chromium (a Selenium ``WebDriver``) that records its console; closed on exit."""
    reason = missing_reason()
    if reason is not None:
        raise RuntimeError(f"cannot start a headless browser: {reason}")
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    browser, driver_path = chromium_paths()
    options = webdriver.ChromeOptions()
    options.binary_location = browser
    for argument in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
                     "--disable-extensions", "--no-first-run", "--hide-scrollbars",
                     f"--window-size={width},{height}"):
        options.add_argument(argument)
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    driver = webdriver.Chrome(service=Service(executable_path=driver_path), options=options)
    try:
        yield driver
    finally:
        driver.quit()


def open_page(driver, page: str | os.PathLike, timeout: float = 10.0) -> None:
    """Load ``page`` (a file) and wait until the document and every image in it have finished loading."""
    from selenium.webdriver.support.ui import WebDriverWait

    driver.get(Path(page).resolve().as_uri())
    WebDriverWait(driver, timeout).until(lambda d: d.execute_script(
        "return document.readyState === 'complete' && Array.from(document.images).every(i => i.complete);"))


def images(driver) -> list[dict]:
    """Every ``<img>``: its ``src``, whether it finished loading and its natural width (0: it did not load)."""
    return driver.execute_script(
        "return Array.from(document.images).map(i => ({src: i.getAttribute('src'), complete: i.complete,"
        " naturalWidth: i.naturalWidth}));")


def page_problems(driver) -> list[str]:
    """Images that did not load and SEVERE console entries of the page loaded last (reading the console log
    empties it)."""
    problems = [f"image {image['src']} did not load" for image in images(driver)
                if not (image["complete"] and image["naturalWidth"] > 0)]
    problems += [f"console: {entry['message']}" for entry in driver.get_log("browser")
                 if entry["level"] == "SEVERE"]
    return problems


def save_screenshot(driver, path: str | os.PathLike, width: int = 1280, max_width: int = 2400,
                    max_height: int = 12000) -> Path:
    """The whole page as one PNG at ``path``: the window is widened (up to ``max_width``) until no table
    needs its horizontal scroll bar, and made as tall as the page (up to ``max_height``)."""
    def viewport(w: int, h: int) -> None:  # the window is larger than the page's viewport by its frame
        driver.set_window_size(w, h)
        frame_w, frame_h = driver.execute_script(
            "return [window.outerWidth - window.innerWidth, window.outerHeight - window.innerHeight];")
        if frame_w or frame_h:
            driver.set_window_size(w + int(frame_w), h + int(frame_h))

    needed = driver.execute_script(
        "return Math.ceil(Math.max(document.documentElement.scrollWidth, ...Array.from("
        "document.querySelectorAll('.scroll'), e => e.scrollWidth + 2 * e.getBoundingClientRect().left)));")
    width = min(max(width, int(needed)), max_width)
    viewport(width, 900)
    height = driver.execute_script("return Math.ceil(document.documentElement.scrollHeight);")
    viewport(width, min(max(int(height), 200), max_height))
    path = Path(path)
    write_bytes_atomic(path, driver.get_screenshot_as_png())
    return path


def screenshot_page(page: str | os.PathLike, path: str | os.PathLike) -> Path:
    """Open ``page`` in a headless Chromium, check that every image loaded and the console shows no error
    (``RuntimeError`` naming each problem otherwise), and save the screenshot at ``path``."""
    with chromium() as driver:
        open_page(driver, page)
        problems = page_problems(driver)
        if problems:
            raise RuntimeError(f"{page} is broken in the browser:\n  " + "\n  ".join(problems))
        return save_screenshot(driver, path)
