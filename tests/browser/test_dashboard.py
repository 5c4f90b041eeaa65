"""The dashboard in a real browser: Debian's headless Chromium driven through Selenium (given
/usr/bin/chromedriver, so nothing is downloaded), against a real `beed serve` on loopback.

It opens the page, submits a bad form and sees the field's error, starts a tiny run from the
form, sees progress arrive without a reload, stops the run, resumes it and stops it again
abandoning the episode in flight, finds its dataset and version, deletes the run; with a
token configured, sees a wrong token refused and the right one accepted; and shows hostile
text (markup, quotes, RTL marks, 10 kB) as text without running any of it. A screenshot of each page goes to $BEED_SCREENSHOTS (default: the test's temporary
folder). Needs the release `beed` (cargo build --release) or $BEED_BIN."""
import os
import re
import subprocess
import time

import pytest
from selenium import webdriver
from selenium.common.exceptions import NoAlertPresentException, StaleElementReferenceException
from selenium.webdriver.chrome.service import Service
from selenium.webdriver.common.by import By
from selenium.webdriver.support import expected_conditions as EC
from selenium.webdriver.support.ui import Select, WebDriverWait

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
BEED = os.environ.get("BEED_BIN", os.path.join(ROOT, "target", "release", "beed"))
CHROMEDRIVER = "/usr/bin/chromedriver"
CHROMIUM = "/usr/bin/chromium"
TOKEN = "browser-test-token-0123456789abcdef"


def serve(data, *args):
    env = dict(os.environ, MUJOCO_GL="egl", RUST_LOG="warn")
    p = subprocess.Popen([BEED, "serve", "--data-dir", str(data), "--listen", "127.0.0.1:0", *args],
                         stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True, env=env)
    line = p.stdout.readline()
    m = re.search(r"listening on (http://[0-9.:]+)", line)
    assert m, f"beed serve did not start: {line!r}"
    return p, m.group(1)


@pytest.fixture
def browser():
    if not (os.path.exists(CHROMEDRIVER) and os.path.exists(CHROMIUM)):
        msg = "chromium and chromium-driver are missing: run scripts/setup.sh --test"
        if os.environ.get("CI"):
            pytest.fail(msg)
        pytest.skip(msg)
    opts = webdriver.ChromeOptions()
    opts.binary_location = CHROMIUM
    # The console, for CSP violations and script errors (test_hostile_text_is_shown_as_text).
    opts.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    for a in ("--headless=new", "--no-sandbox", "--disable-dev-shm-usage", "--window-size=1280,1000"):
        opts.add_argument(a)
    d = webdriver.Chrome(service=Service(CHROMEDRIVER), options=opts)
    yield d
    d.quit()


@pytest.fixture
def shots(tmp_path):
    out = os.environ.get("BEED_SCREENSHOTS") or str(tmp_path / "screenshots")
    os.makedirs(out, exist_ok=True)
    return lambda d, name: d.save_screenshot(os.path.join(out, f"{name}.png"))


def close(d, proc):
    """Dismisses an alert a failed test may have left open, then stops the daemon."""
    try:
        d.switch_to.alert.dismiss()
    except NoAlertPresentException:
        pass
    proc.terminate()
    proc.wait(60)


def wait(d, cond, secs=60):
    # The live lists re-render their rows on each progress event, so an element found a moment
    # ago can be stale by the time it is read: such a condition is tried again, not failed.
    return WebDriverWait(d, secs, poll_frequency=0.2,
                         ignored_exceptions=(StaleElementReferenceException,)).until(cond)


def row_text(d, css, secs=60):
    """The text of a row of a live list, read from a freshly found element."""
    return wait(d, lambda d: d.find_element(By.CSS_SELECTOR, css).text, secs)


def click_link_in_row(d, css, link, secs=60):
    """Clicks a link in a row of a live list, finding the row again if it was re-rendered."""
    def click(d):
        d.find_element(By.CSS_SELECTOR, css).find_element(By.LINK_TEXT, link).click()
        return True
    wait(d, click, secs)


def text_of(d, css):
    return d.find_element(By.CSS_SELECTOR, css).text


def accept_confirm(d):
    wait(d, EC.alert_is_present(), 10)
    d.switch_to.alert.accept()


def assert_form_offers_the_catalog(d):
    """The start form's domain and method choices are the daemon's catalog (its registries)."""
    catalog = d.execute_async_script(
        "const done = arguments[0]; fetch('/v1/catalog').then((r) => r.json()).then(done);")
    for field in ("domain", "method"):
        offered = [o.get_attribute("value") for o in Select(d.find_element(By.ID, f"f-{field}")).options]
        assert offered == [e["name"] for e in catalog[field + "s"]], (field, offered)
    assert "drawer" in [e["name"] for e in catalog["domains"]]


def test_start_watch_stop_find_and_delete_a_run(tmp_path, browser, shots):
    proc, base = serve(tmp_path / "data")
    d = browser
    try:
        d.get(base + "/")
        wait(d, lambda d: "No runs yet" in text_of(d, "main"))
        # Marks this page load: a reload would lose it.
        d.execute_script("window.__sameLoad = 'yes'")

        # A bad form: the API's error shows next to the field it names.
        d.find_element(By.LINK_TEXT, "Start a run").click()
        wait(d, EC.presence_of_element_located((By.ID, "start-form")))
        assert_form_offers_the_catalog(d)
        Select(d.find_element(By.ID, "f-preset")).select_by_value("tiny")
        for field, value in (("run_id", "ui"), ("dataset", "ui-ds"), ("episodes", "0"), ("examples", "4")):
            e = d.find_element(By.ID, f"f-{field}")
            e.clear()
            e.send_keys(value)
        d.find_element(By.ID, "start").click()
        err = wait(d, lambda d: text_of(d, "#err-episodes") or None)
        assert "episodes" in err and "between 1" in err, err
        assert d.find_element(By.ID, "f-episodes").get_attribute("aria-invalid") == "true"
        shots(d, "start-form-error")

        # A tiny run from the form.
        e = d.find_element(By.ID, "f-episodes")
        e.clear()
        e.send_keys("200")
        d.find_element(By.ID, "start").click()
        wait(d, lambda d: d.current_url.endswith("#/run/ui"))

        # Progress arrives without a reload.
        def progressed(n):
            def done(d):
                m = re.search(r"(\d+)/200 episodes", text_of(d, "#run-summary"))
                return m and int(m.group(1)) >= n and m
            return done
        wait(d, progressed(2), 180)
        # A dozen episodes, so that the screenshot's charts show curves, not single points.
        wait(d, progressed(12), 240)
        assert d.execute_script("return window.__sameLoad") == "yes", "the page reloaded"
        assert "null" not in text_of(d, "#run-summary"), text_of(d, "#run-summary")
        assert "undefined" not in text_of(d, "main")
        wait(d, lambda d: d.find_element(By.CSS_SELECTOR, ".frames img").get_attribute("src").startswith("blob:"))
        shots(d, "run")

        # The list shows it too, live (a hash change, not a load).
        d.find_element(By.LINK_TEXT, "Runs").click()
        text = row_text(d, 'tr[data-run="ui"]')
        assert "running" in text and "/200" in text, text
        shots(d, "runs")
        click_link_in_row(d, 'tr[data-run="ui"]', "ui")
        wait(d, lambda d: "/200 episodes" in text_of(d, "#run-summary"))

        # Stop it (finish the episode in flight), confirmed.
        d.find_element(By.ID, "stop-finish").click()
        accept_confirm(d)
        wait(d, lambda d: "stopped" in text_of(d, "#run-summary"), 120)
        assert d.execute_script("return window.__sameLoad") == "yes"

        # Resume it from the page and see it collect again; then stop it now, abandoning the
        # episode in flight (confirmed).
        stopped_at = int(re.search(r"(\d+)/200 episodes", text_of(d, "#run-summary")).group(1))
        wait(d, EC.element_to_be_clickable((By.ID, "resume"))).click()
        wait(d, progressed(stopped_at + 2), 180)
        assert "running" in text_of(d, "#run-summary"), text_of(d, "#run-summary")
        wait(d, EC.element_to_be_clickable((By.ID, "stop-abandon"))).click()
        accept_confirm(d)
        wait(d, lambda d: "stopped" in text_of(d, "#run-summary"), 120)
        assert d.find_element(By.ID, "resume").is_enabled()
        assert d.execute_script("return window.__sameLoad") == "yes"
        shots(d, "run-resumed-then-abandoned")

        # Its dataset and its new version are listed.
        d.find_element(By.LINK_TEXT, "Datasets").click()
        text = row_text(d, 'tr[data-dataset="ui-ds"]')
        assert re.search(r"v0000\d\d", text), text
        click_link_in_row(d, 'tr[data-dataset="ui-ds"]', "ui-ds")
        wait(d, EC.presence_of_element_located((By.CSS_SELECTOR, "#versions tbody tr")))
        assert "(CURRENT)" in text_of(d, "#versions")
        shots(d, "dataset")

        # Delete the run (confirmed): gone from the list; the dataset stays.
        d.get(base + "/#/run/ui")
        btn = wait(d, EC.element_to_be_clickable((By.ID, "delete-run")))
        btn.click()
        accept_confirm(d)
        wait(d, lambda d: d.current_url.endswith("#/"))
        wait(d, lambda d: "No runs yet" in text_of(d, "main"))
        assert not (tmp_path / "data" / "runs" / "ui").exists()
        assert (tmp_path / "data" / "datasets" / "ui-ds" / "CURRENT").exists()
        shots(d, "runs-after-delete")
    finally:
        proc.terminate()
        proc.wait(60)


def test_a_run_from_uploaded_example_photos(tmp_path, browser, shots):
    from PIL import Image
    photos = []
    for i, rgb in enumerate([(220, 60, 140), (200, 80, 150), (230, 50, 120)]):
        p = tmp_path / f"photo-{i}.png"
        Image.new("RGB", (96, 80), rgb).save(p)
        photos.append(str(p))
    proc, base = serve(tmp_path / "data")
    d = browser
    try:
        d.get(base + "/#/start")
        wait(d, EC.presence_of_element_located((By.ID, "start-form")))
        assert_form_offers_the_catalog(d)
        Select(d.find_element(By.ID, "f-preset")).select_by_value("tiny")
        Select(d.find_element(By.ID, "f-method")).select_by_value("random")
        for field, value in (("run_id", "photos"), ("episodes", "1")):
            e = d.find_element(By.ID, f"f-{field}")
            e.clear()
            e.send_keys(value)
        d.find_element(By.ID, "f-files").send_keys("\n".join(photos))
        d.find_element(By.ID, "start").click()
        wait(d, lambda d: d.current_url.endswith("#/run/photos"))
        wait(d, lambda d: "finished" in text_of(d, "#run-summary"), 120)
        wait(d, lambda d: d.find_element(By.CSS_SELECTOR, ".examples img").get_attribute("src").startswith("blob:"))
        img = d.find_element(By.CSS_SELECTOR, ".examples img")
        # The contact sheet of the 3 uploaded photos, fitted to the 64x64 camera: 2 columns.
        w = d.execute_script("return arguments[0].naturalWidth", img)
        assert w == 2 * (64 + 2), w
        cfg = text_of(d, "#run-config")
        assert "es-" in cfg, cfg
    finally:
        proc.terminate()
        proc.wait(60)


def test_a_wrong_token_is_refused_and_the_right_one_accepted(tmp_path, browser, shots):
    tf = tmp_path / "token"
    tf.write_text(TOKEN)
    cfg = tmp_path / "daemon.toml"
    cfg.write_text("token_protects_reads = true\n")
    proc, base = serve(tmp_path / "data", "--token-file", str(tf), "--config", str(cfg))
    d = browser
    try:
        d.get(base + "/")
        wait(d, EC.visibility_of_element_located((By.ID, "token-form")))
        d.find_element(By.ID, "token").send_keys("not-the-token")
        d.find_element(By.CSS_SELECTOR, "#token-form button").click()
        err = wait(d, lambda d: text_of(d, "#token-error") or None)
        assert "wrong" in err, err
        shots(d, "token-refused")
        e = d.find_element(By.ID, "token")
        e.clear()
        e.send_keys(TOKEN)
        d.find_element(By.CSS_SELECTOR, "#token-form button").click()
        wait(d, lambda d: "No runs yet" in text_of(d, "main"))
        assert not d.find_element(By.ID, "token-form").is_displayed()
        wait(d, lambda d: text_of(d, "#live") == "live")
    finally:
        close(d, proc)


# Markup, quotes, an RTL override and a long tail: text that a page building DOM from strings
# would run or mangle.
HOSTILE = ("<script>alert(1)</script><img src=x onerror=alert(2)>\"'&amp;"
           "\u202egnp.exe<b>bold</b>" + "x" * 10_000)


def post_json(base, path, body):
    import json
    import urllib.error
    import urllib.request
    req = urllib.request.Request(base + path, data=json.dumps(body).encode(),
                                 headers={"content-type": "application/json"})
    try:
        with urllib.request.urlopen(req) as r:
            return r.status, json.loads(r.read())
    except urllib.error.HTTPError as e:
        return e.code, json.loads(e.read())


def assert_nothing_ran(d):
    """No alert opened, no element came from the hostile markup, no console error (a CSP
    violation or a script error is logged at SEVERE; an HTTP error answer the page asked for,
    such as the 422 of a refused form, is logged as a failed load and is expected)."""
    with pytest.raises(NoAlertPresentException):
        d.switch_to.alert.text
    assert not d.find_elements(By.CSS_SELECTOR, "main img[src='x'], main b, main script")
    severe = [e["message"] for e in d.get_log("browser") if e["level"] == "SEVERE"
              and "favicon" not in e["message"] and "Failed to load resource" not in e["message"]]
    assert not severe, severe


def test_hostile_text_is_shown_as_text(tmp_path, browser, shots):
    """Task text, an uploaded file's name and error messages that echo them carry markup,
    quotes, an RTL mark and 10 kB: the page shows each as text, runs nothing, and keeps working."""
    bad = tmp_path / ("<img src=x onerror=alert(3)>\"'\u202e.png")
    bad.write_bytes(b"not a png at all")
    proc, base = serve(tmp_path / "data")
    d = browser
    try:
        code, body = post_json(base, "/v1/runs", {
            "run_id": "hostile", "preset": "tiny", "method": "random", "episodes": 1,
            "examples": 2, "task": HOSTILE})
        assert code == 201, body
        d.get(base + "/#/run/hostile")
        wait(d, lambda d: "finished" in text_of(d, "#run-summary"), 120)
        wait(d, lambda d: "alert(1)" in text_of(d, "#run-config"))
        cfg = text_of(d, "#run-config")
        assert "<script>alert(1)</script><img src=x onerror=alert(2)>" in cfg, cfg[:300]
        assert "<b>bold</b>" in cfg
        assert_nothing_ran(d)
        shots(d, "hostile-run")

        # An error that echoes the text: a run id the daemon refuses, typed into the form.
        d.get(base + "/#/start")
        wait(d, EC.presence_of_element_located((By.ID, "start-form")))
        Select(d.find_element(By.ID, "f-preset")).select_by_value("tiny")
        e = d.find_element(By.ID, "f-run_id")
        e.clear()
        e.send_keys(HOSTILE[:200])
        d.find_element(By.ID, "start").click()
        err = wait(d, lambda d: text_of(d, "#err-run_id") or None)
        assert "<script>alert(1)</script>" in err and "letters, digits" in err, err
        assert_nothing_ran(d)

        # An uploaded file whose name is markup, refused with a message that names it.
        e.clear()
        e.send_keys("upload-ok")
        d.find_element(By.ID, "f-files").send_keys(str(bad))
        d.find_element(By.ID, "start").click()
        err = wait(d, lambda d: text_of(d, "#err-file") or None)
        assert "onerror=alert(3)" in err, err
        assert_nothing_ran(d)
        shots(d, "hostile-form")

        # And the page still works: the runs list shows the hostile run, finished.
        d.get(base + "/#/")
        wait(d, lambda d: "hostile" in text_of(d, "main") and "finished" in text_of(d, "main"))
        assert_nothing_ran(d)
    finally:
        close(d, proc)

