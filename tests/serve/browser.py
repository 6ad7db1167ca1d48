"""soltex serve's page in a real browser: headless Chromium (Debian's `chromium` and
`chromium-driver`) driven through WebDriver by selenium. Run by tests/serve.rs, which starts
the server (and kills it by its PID); this script only drives the page and reports.

    browser.py URL SCENE REPORT.json SCREENSHOT.png

Steps (each bounded by a WebDriver wait): the first frame appears; a slider dragged with the
mouse changes the image; timed control changes (full frames and previews, from the control's
event to the pixels in the canvas, measured by the page); an edit of the scene file re-renders
it; a broken scene shows its located error (the text goes into the report, where the Rust test
compares it with what `soltex check` prints); the fixed scene gives an image again; a click
answers as `pick`; the command line to copy carries the --set; the normal AOV view differs; a
request without the token is refused (403). The screenshot is taken once the page is good again.
"""

import json
import statistics
import sys
import tempfile
import time
import urllib.error
import urllib.request

from selenium import webdriver
from selenium.webdriver.chrome.service import Service
from selenium.webdriver.common.action_chains import ActionChains
from selenium.webdriver.common.by import By
from selenium.webdriver.support.ui import WebDriverWait

URL, SCENE, REPORT, SHOT = sys.argv[1:5]
WAIT = 90  # seconds, for any one step (the machine may be loaded)


def browser():
    opts = webdriver.ChromeOptions()
    opts.binary_location = "/usr/bin/chromium"
    for flag in [
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-quic",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        "--disable-dev-shm-usage",
        "--window-size=1400,900",
        "--user-data-dir=" + tempfile.mkdtemp(prefix="soltex-chromium-"),
    ]:
        opts.add_argument(flag)
    return webdriver.Chrome(service=Service(executable_path="/usr/bin/chromedriver"), options=opts)


def state(d, key):
    return d.execute_script("return window.soltex && window.soltex[arguments[0]];", key)


def pixels(d):
    return d.execute_script("return document.getElementById('frame').toDataURL();")


def wait_full_after(d, n, what):
    """Waits until the page shows more than `n` full frames."""
    WebDriverWait(d, WAIT, poll_frequency=0.02).until(
        lambda d: (state(d, "fullRenders") or 0) > n, what
    )


def write(path, text):
    with open(path, "w", encoding="utf-8") as f:
        f.write(text)


def main():
    report = {}
    original = open(SCENE, encoding="utf-8").read()
    d = browser()
    try:
        d.set_page_load_timeout(WAIT)
        d.set_script_timeout(WAIT)
        d.get(URL)
        wait_full_after(d, 0, "the first frame")
        first = pixels(d)
        report["first_status"] = d.find_element(By.ID, "status").text

        # A slider dragged with the mouse: previews while it moves, a full frame on release.
        slider = d.find_element(By.CSS_SELECTOR, "input[type=range][data-param=Fact]")
        n = state(d, "fullRenders")
        ActionChains(d).click_and_hold(slider).move_by_offset(60, 0).pause(0.3).move_by_offset(
            40, 0
        ).release().perform()
        wait_full_after(d, n, "a full frame after the drag")
        dragged = pixels(d)
        assert dragged != first, "the image did not change when the slider moved"
        report["after_drag_value"] = d.find_element(
            By.CSS_SELECTOR, "input[type=number][data-param=Fact]"
        ).get_attribute("value")
        report["renders_during_drag"] = state(d, "renders")

        # Timed control changes: the page measures from the control's event to the pixels.
        def timed(kind, value):
            before = state(d, "renders")
            d.execute_script(
                "const s = document.querySelector('input[type=range][data-param=Fact]');"
                "s.value = arguments[0]; s.dispatchEvent(new Event(arguments[1]));",
                value,
                "change" if kind == "full" else "input",
            )
            WebDriverWait(d, WAIT, poll_frequency=0.005).until(
                lambda d: state(d, "renders") > before and state(d, "lastKind") == kind,
                kind + " render",
            )
            return state(d, "lastMs"), state(d, "serverMs")

        for kind in ["full", "preview"]:
            times = [timed(kind, 0.3 + 0.1 * i) for i in range(8)]
            report[kind + "_page_ms"] = [round(t[0], 1) for t in times]
            report[kind + "_server_ms"] = [t[1] for t in times]
            report[kind + "_page_ms_median"] = statistics.median(t[0] for t in times)
        n = state(d, "fullRenders")
        d.execute_script(
            "const s = document.querySelector('input[type=range][data-param=Fact]');"
            "s.value = 1.2; s.dispatchEvent(new Event('change'));"
        )
        wait_full_after(d, n, "the frame at Fact = 1.2")

        # An edit of the scene file re-renders (the server watches it).
        before = pixels(d)
        n = state(d, "fullRenders")
        write(SCENE, original.replace("PutColor( F1, 135, 0.5, 1.0 )", "PutColor( F1, 220, 0.5, 1.0 )"))
        wait_full_after(d, n, "a re-render after the scene was edited")
        assert pixels(d) != before, "the edited scene rendered the same image"

        # Broken: the located error, as the CLI prints it.
        broken = original.replace("DRAW F1;", "DRAW F1 +;")
        write(SCENE, broken)
        WebDriverWait(d, WAIT).until(
            lambda d: d.find_element(By.ID, "diag").text.strip() != "", "the located error"
        )
        report["broken_text"] = broken
        report["diag"] = d.execute_script("return document.getElementById('diag').textContent;")
        assert "failed" in d.find_element(By.TAG_NAME, "body").get_attribute("class")

        # Fixed: an image again, the error gone.
        n = state(d, "fullRenders")
        write(SCENE, original)
        wait_full_after(d, n, "an image after the fix")
        assert d.find_element(By.ID, "diag").text.strip() == "", "the error stayed after the fix"
        fixed = pixels(d)
        assert fixed != first, "expected the image at Fact = 1.2, not the first one"

        # A click answers as `pick`.
        canvas = d.find_element(By.ID, "frame")
        ActionChains(d).move_to_element(canvas).click().perform()
        WebDriverWait(d, WAIT).until(
            lambda d: d.find_element(By.ID, "pick").text.startswith("pixel ("), "pick's answer"
        )
        report["pick"] = d.find_element(By.ID, "pick").text
        report["command"] = d.find_element(By.ID, "cmd").text

        # The normal AOV view differs from the colours; back to colours for the screenshot.
        n = state(d, "fullRenders")
        d.execute_script(
            "const a = document.getElementById('aov'); a.value = 'normal';"
            "a.dispatchEvent(new Event('change'));"
        )
        wait_full_after(d, n, "the normal view")
        assert pixels(d) != fixed, "the normal view looks like the colours"
        n = state(d, "fullRenders")
        d.execute_script(
            "const a = document.getElementById('aov'); a.value = '';"
            "a.dispatchEvent(new Event('change'));"
        )
        wait_full_after(d, n, "the colours again")
        time.sleep(0.2)
        d.save_screenshot(SHOT)
    finally:
        d.quit()

    # Without the token: refused.
    bare = URL.split("?")[0]
    try:
        urllib.request.urlopen(bare, timeout=30)
        report["no_token_status"] = 200
    except urllib.error.HTTPError as e:
        report["no_token_status"] = e.code
    write(REPORT, json.dumps(report, indent=1))


if __name__ == "__main__":
    main()
