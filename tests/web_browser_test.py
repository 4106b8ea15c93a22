#!/usr/bin/python3
"""The web status page in a real browser (headless Chromium through Selenium): what a user sees.

A tiny study is run into a database and `shearstudy serve` serves it; the runs table must have one row per run
with the stored values, a run's charts must have drawn its stored samples (read back from the Chart objects),
the transition view must show the C_t that `analyze transition` finds, and the console must stay free of errors.
Then `shearstudy run --serve` runs a slower study: a run that finishes while the page is open must appear in the
table without a reload. Exit status 0 when every check holds. ctest runs it (label "browser"). The README's
screenshots are of a database of studies/quick.json:
  ./build/shearstudy serve --db quick.sqlite --port 8766 &
  /usr/bin/python3 tests/web_browser_test.py --url http://127.0.0.1:8766/ --run 11 --screenshots docs/figures
"""
import argparse
import json
import math
import os
import re
import shutil
import signal
import sqlite3
import subprocess
import sys
import tempfile
import time

from selenium import webdriver
from selenium.webdriver.chrome.service import Service
from selenium.webdriver.common.by import By

TINY_BASE = {"box": 4, "max_strain": 2, "min_strain": 0.5, "sample_interval": 0.05, "check_interval": 0.25,
             "min_samples": 5, "target_error": 0.05}

failures = []

# The runs table as a user reads it: each row's run id and the text of each cell by its column.
TABLE_ROWS = """return [...document.querySelectorAll('#runs-table tbody tr')].map(tr => ({id: tr.dataset.runId,
  cells: Object.fromEntries([...tr.children].map(td => [td.dataset.column, td.textContent]))}));"""


def check(condition, what):
    if not condition:
        failures.append(what)
        print(f"FAILED: {what}", flush=True)


def four_digits(x):
    """What the page prints for a stored number: four significant digits."""
    return float(f"{x:.4g}")


def start(binary, args, cwd):
    """The binary in the background; returns the process and the port of the URL it prints."""
    out = open(os.path.join(cwd, "process.out"), "w+")
    process = subprocess.Popen([binary] + args, cwd=cwd, stdout=out, stderr=subprocess.STDOUT,
                               stdin=subprocess.DEVNULL)
    deadline = time.time() + 120
    while time.time() < deadline:
        out.seek(0)
        text = out.read()
        match = re.search(r"http://127\.0\.0\.1:(\d+)/", text)
        if match:
            return process, int(match.group(1)), text
        if process.poll() is not None:
            raise RuntimeError(f"{args[0]} ended: {text}")
        time.sleep(0.05)
    raise RuntimeError("no URL printed")


def wait_for(driver, script, timeout=30, what=""):
    """Polls a JavaScript expression until it is truthy; returns its value (None after the timeout)."""
    deadline = time.time() + timeout
    while time.time() < deadline:
        value = driver.execute_script(f"return {script};")
        if value:
            return value
        time.sleep(0.1)
    check(False, f"timed out waiting for {what or script}")
    return None


def browser():
    options = webdriver.ChromeOptions()
    options.binary_location = "/usr/bin/chromium"
    for flag in ["--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage", "--no-proxy-server",
                 "--window-size=1400,1000"]:
        options.add_argument(flag)
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    return webdriver.Chrome(service=Service("/usr/bin/chromedriver"), options=options)


def console_errors(driver):
    return [entry for entry in driver.get_log("browser") if entry["level"] == "SEVERE"]


def screenshot(driver, directory, name):
    if directory:
        driver.save_screenshot(os.path.join(directory, name))


def served_database(args, work, driver):
    db = os.path.join(work, "tiny.sqlite")
    study = {"name": "tiny", "base": TINY_BASE, "grids": [{"C": [0.5, 0.6], "kstar": [1e3, 1e4]}]}
    with open(os.path.join(work, "tiny.json"), "w") as f:
        json.dump(study, f)
    subprocess.run([args.binary, "run", "tiny.json", "--db", "tiny.sqlite", "--threads", "2", "--quiet"], cwd=work,
                   check=True, stdout=subprocess.DEVNULL)
    # What `analyze transition` finds, on a copy (it records its result in the database it reads).
    shutil.copy(db, os.path.join(work, "copy.sqlite"))
    analyzed = json.loads(subprocess.run([args.binary, "analyze", "transition", "--db", "copy.sqlite", "--json"],
                                         cwd=work, check=True, capture_output=True, text=True).stdout)
    expected_ct = analyzed["studies"][0]["families"][0]["C_t"]
    stored = sqlite3.connect(f"file:{db}?mode=ro", uri=True)
    runs = stored.execute("select id, status, C, kstar, total_strain from runs order by id").fetchall()
    results = {(run_id, q): (mean, err) for run_id, q, mean, err in
               stored.execute("select run_id, quantity, mean, stderr from results")}

    server, port, _ = start(args.binary, ["serve", "--db", "tiny.sqlite", "--port", "0"], work)
    url = f"http://127.0.0.1:{port}/"
    try:
        driver.get(url + "#runs")
        wait_for(driver, f"document.querySelectorAll('#runs-table tbody tr').length === {len(runs)}",
                 what="one table row per run")
        # Read in one script: the table is redrawn at every poll, which makes element handles stale.
        rows = driver.execute_script(TABLE_ROWS)
        check(len(rows) == len(runs), f"runs table has {len(rows)} rows, the database {len(runs)} runs")
        for row in rows:
            run_id = int(row["id"])
            run = next(r for r in runs if r[0] == run_id)
            cell = row["cells"]
            check(cell["status"] == run[1], f"run {run_id}: status {cell['status']!r}, stored {run[1]!r}")
            check(float(cell["C"]) == four_digits(run[2]), f"run {run_id}: C {cell['C']}, stored {run[2]}")
            check(float(cell["kstar"]) == four_digits(run[3]), f"run {run_id}: kstar {cell['kstar']}")
            shown = cell["total_strain"].split(" / ")[0]
            check(float(shown) == four_digits(run[4]), f"run {run_id}: strain {shown}, stored {run[4]}")
            mean, err = results[(run_id, "P")]
            shown_mean, shown_err = cell["P"].split(" ± ")
            check(float(shown_mean) == four_digits(mean) and float(shown_err) == float(f"{err:.2g}"),
                  f"run {run_id}: P shown {cell['P']}, stored {mean} +- {err}")
        screenshot(driver, args.screenshots, "web-runs.png")

        # Sorting by a column, as a click on its header asks.
        driver.find_element(By.CSS_SELECTOR, "#runs-table th[data-key='P']").click()
        shown = driver.execute_script("return [...document.querySelectorAll(\"#runs-table td[data-column='P']\")]"
                                      ".map(td => JSON.parse(td.dataset.value));")
        check(shown == sorted(shown), f"sorted by P: {shown}")

        # One run: every chart has drawn the stored samples.
        driver.get(url + "#run=1")
        samples = stored.execute("select strain, sigma_xy, P from samples where run_id = 1 order by sample_index").fetchall()
        drawn = wait_for(driver, "Chart.getChart('chart-sigma_xy') && Chart.getChart('chart-sigma_xy').getDatasetMeta(0).data.length",
                         what="the sigma_xy chart")
        check(drawn == len(samples), f"sigma_xy chart drew {drawn} points, the run has {len(samples)} samples")
        points = driver.execute_script("return Chart.getChart('chart-P').data.datasets[0].data;")
        check([(p["x"], p["y"]) for p in points] == [(s[0], s[2]) for s in samples], "P chart's points are the samples")
        names = driver.execute_script("return Chart.getChart('chart-P').data.datasets.map(d => d.label);")
        check("steady mean" in names and "transient cut" in names, f"P chart marks the cut and the mean: {names}")
        screenshot(driver, args.screenshots, "web-run.png")

        # The transition: C_t as analyze transition finds it.
        driver.get(url + "#transition")
        text = wait_for(driver, "document.getElementById('ct-0') && document.getElementById('ct-0').textContent",
                        what="C_t")
        shown = re.match(r"C_t = (\S+) ± (\S+)", text or "")
        check(shown and float(shown.group(1)) == four_digits(expected_ct["value"]) and
              float(shown.group(2)) == float(f"{expected_ct['err']:.2g}"),
              f"C_t shown {text!r}, analyze finds {expected_ct['value']} +- {expected_ct['err']}")
        value = driver.execute_script("return JSON.parse(document.getElementById('ct-0').dataset.value);")
        check(value == expected_ct["value"], f"C_t {value}, analyze finds {expected_ct['value']}")
        curves = wait_for(driver, "Chart.getChart('transition-0') && Chart.getChart('transition-0').getDatasetMeta(0).data.length",
                          what="the transition chart")
        check(curves == 2, f"transition chart's first curve drew {curves} points (two C values)")
        screenshot(driver, args.screenshots, "web-transition.png")

        driver.get(url + "#study")
        wait_for(driver, "document.querySelector('#card-runs')", what="the study view")
        counts = driver.execute_script("return Object.fromEntries([...document.querySelectorAll('#card-runs [data-status]')]"
                                       ".map(e => [e.dataset.status, Number(e.dataset.count)]));")
        stored_counts = dict(stored.execute("select status, count(*) from runs group by status").fetchall())
        check(all(counts[s] == n for s, n in stored_counts.items()), f"study counts {counts}, stored {stored_counts}")
        errors = console_errors(driver)
        check(not errors, f"console errors: {errors}")
    finally:
        server.send_signal(signal.SIGTERM)
        check(server.wait(timeout=30) == 0, "serve ends with status 0 on SIGTERM")


def live_study(args, work, driver):
    # Three runs of about ten seconds each (strain 200 of 61 particles), one thread: while the page loads, the
    # first runs and the others wait, and at least one finishes while the page is open.
    base = dict(TINY_BASE, max_strain=200, min_strain=200)
    study = {"name": "live", "base": base, "grids": [{"C": [0.5, 0.55, 0.6], "kstar": [1e3]}]}
    with open(os.path.join(work, "live.json"), "w") as f:
        json.dump(study, f)
    process, port, _ = start(args.binary, ["run", "live.json", "--db", "live.sqlite", "--threads", "1", "--serve", "0"],
                             work)
    try:
        driver.get(f"http://127.0.0.1:{port}/#runs")
        driver.execute_script("window.notReloaded = true;")
        wait_for(driver, "document.querySelectorAll('#runs-table tbody tr').length === 3", what="the live runs table")
        finished = "[...document.querySelectorAll(\"#runs-table td[data-column='status']\")]" \
                   ".filter(td => ['done', 'not_converged'].includes(td.textContent)).length"
        before = driver.execute_script(f"return {finished};")
        running = wait_for(driver, "[...document.querySelectorAll(\"#runs-table td[data-column='status']\")]"
                           ".some(td => td.textContent.startsWith('running'))", what="a running run")
        check(bool(running), "a running run shows as running")
        driver.get(f"http://127.0.0.1:{port}/#study")
        driver.execute_script("window.notReloaded = true;")
        wait_for(driver, "document.querySelector('#card-live')", what="the live card")
        screenshot(driver, args.screenshots, "web-study.png")
        driver.execute_script("location.hash = '#runs';")
        after = wait_for(driver, f"({finished}) > {before} && ({finished})", timeout=300,
                         what="a run finishing while the page is open")
        check(bool(after), f"finished runs went from {before} to {after} without a reload")
        check(driver.execute_script("return window.notReloaded === true;"), "the page was not reloaded")
        check(driver.execute_script("return !document.getElementById('stop-button').hidden;"),
              "run --serve shows the stop button")
        errors = console_errors(driver)
        check(not errors, f"console errors: {errors}")
    finally:
        check(process.wait(timeout=600) == 0, "the live study finishes with status 0")


def screenshots_of(url, directory, run_id):
    """The four views of a page already served (say a study running with --serve), into `directory`."""
    os.makedirs(directory, exist_ok=True)
    driver = browser()
    try:
        for view, ready, name in [("study", "#card-runs", "web-study.png"), ("runs", "#runs-table tbody tr", "web-runs.png"),
                                  (f"run={run_id}", "#run-charts canvas", "web-run.png"),
                                  ("transition", "#transition-families canvas", "web-transition.png")]:
            driver.get(f"{url}#{view}")
            wait_for(driver, f"document.querySelector('{ready}')", what=view)
            time.sleep(1)
            screenshot(driver, directory, name)
    finally:
        driver.quit()
    return 0 if not failures else 1


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--binary")
    parser.add_argument("--screenshots", help="directory for the README's screenshots (default: none)")
    parser.add_argument("--url", help="only take the screenshots of this page (with --screenshots and --run)")
    parser.add_argument("--run", type=int, default=1, help="the run whose view --url shoots")
    args = parser.parse_args()
    if args.url:
        return screenshots_of(args.url, args.screenshots, args.run)
    if not args.binary:
        parser.error("--binary is required")
    args.binary = os.path.abspath(args.binary)
    if args.screenshots:
        os.makedirs(args.screenshots, exist_ok=True)
    work = tempfile.mkdtemp(prefix="shearstudy_web_browser_")
    driver = browser()
    try:
        served_database(args, work, driver)
        live_study(args, work, driver)
    finally:
        driver.quit()
        shutil.rmtree(work, ignore_errors=True)
    checks = "every check held" if not failures else f"{len(failures)} check(s) failed"
    print(f"web browser test: {checks}")
    return 0 if not failures else 1


if __name__ == "__main__":
    sys.exit(main())
