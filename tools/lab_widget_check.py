"""Open a notebook in JupyterLab in headless Chromium, run it, drag its first slider, and screenshot before/after.

A check of what a person sees (README: "every widget moves"), not a test: it needs Playwright, which the kit
does not pin (``python3 -m venv /tmp/pw && /tmp/pw/bin/pip install playwright``), and the distribution's
Chromium (``apt-get install chromium``); Playwright's own browser download is not used.

    /tmp/pw/bin/python tools/lab_widget_check.py notebooks/01_floorplan_gvd.ipynb results/lab

starts ``jupyter lab`` from the kit's ``.venv`` on a free port, runs every cell, drags the first
``ipywidgets`` slider by +120 px, and writes ``before.png`` / ``after.png`` (the widget's output area) and
``page.png`` into the output folder; it prints the slider's value before and after and whether the output
image changed.  Exit 1 when no slider appears or the output did not change.
"""
from __future__ import annotations

import hashlib
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

from playwright.sync_api import sync_playwright

REPO = Path(__file__).resolve().parents[1]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def start_lab(port: int) -> subprocess.Popen:
    cmd = [str(REPO / ".venv/bin/jupyter"), "lab", "--no-browser", f"--port={port}", "--allow-root", "--IdentityProvider.token=",
           "--ServerApp.password=", "--ServerApp.disable_check_xsrf=True", "--LabApp.expose_app_in_browser=True",
           f"--ServerApp.root_dir={REPO}"]
    lab = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    for _ in range(120):
        try:
            urllib.request.urlopen(f"http://127.0.0.1:{port}/lab", timeout=2)
            return lab
        except OSError:
            time.sleep(1)
    lab.kill()
    raise SystemExit("error: jupyter lab did not start within 120 s")


def digest(png: bytes) -> str:
    return hashlib.sha256(png).hexdigest()[:12]


def main(notebook: str, out: str) -> int:
    out_dir = Path(out)
    out_dir.mkdir(parents=True, exist_ok=True)
    rel = Path(notebook).resolve().relative_to(REPO)
    port = free_port()
    lab = start_lab(port)
    try:
        with sync_playwright() as pw:
            browser = pw.chromium.launch(executable_path="/usr/bin/chromium",
                                         args=["--no-sandbox", "--disable-gpu"])
            page = browser.new_page(viewport={"width": 1400, "height": 1000})
            page.goto(f"http://127.0.0.1:{port}/lab/tree/{rel}", wait_until="domcontentloaded")
            page.wait_for_function("window.jupyterapp && window.jupyterapp.shell.currentWidget", timeout=120_000)
            page.wait_for_timeout(5000)           # the kernel starts
            page.evaluate("window.jupyterapp.commands.execute('notebook:run-all-cells')")
            handle = page.locator(".widget-slider .noUi-handle").first
            handle.wait_for(state="visible", timeout=300_000)
            page.wait_for_function(   # every cell has run: no execution prompt shows "[*]"
                "!Array.from(document.querySelectorAll('.jp-InputPrompt')).some(p => p.textContent.includes('*'))",
                timeout=600_000)
            handle.scroll_into_view_if_needed()
            slider = handle.locator("xpath=ancestor::div[contains(@class,'widget-slider')][1]")
            area = slider.locator("xpath=ancestor::div[contains(@class,'jp-OutputArea')][1]")
            readout = slider.locator("xpath=..").locator(".widget-readout").first
            before_value, before = readout.inner_text(), area.screenshot(path=str(out_dir / "before.png"))
            box = handle.bounding_box()
            page.mouse.move(box["x"] + box["width"] / 2, box["y"] + box["height"] / 2)
            page.mouse.down()
            page.mouse.move(box["x"] + box["width"] / 2 + 120, box["y"] + box["height"] / 2, steps=12)
            page.mouse.up()
            page.wait_for_timeout(1500)
            page.wait_for_function(
                "!Array.from(document.querySelectorAll('.jp-InputPrompt')).some(p => p.textContent.includes('*'))",
                timeout=300_000)
            page.wait_for_timeout(3000)
            after_value, after = readout.inner_text(), area.screenshot(path=str(out_dir / "after.png"))
            page.screenshot(path=str(out_dir / "page.png"))
            browser.close()
    finally:
        lab.terminate()
        lab.wait(timeout=30)
    changed = digest(before) != digest(after)
    print(f"{rel}: slider {before_value} -> {after_value}; output image {digest(before)} -> {digest(after)} "
          f"({'changed' if changed else 'UNCHANGED'}); screenshots in {out_dir}")
    return 0 if changed and before_value != after_value else 1


if __name__ == "__main__":
    if len(sys.argv) != 3:
        raise SystemExit("usage: lab_widget_check.py NOTEBOOK OUT_DIR")
    sys.exit(main(sys.argv[1], sys.argv[2]))
