"""Shared test helpers (imported by the test modules; pytest puts tests/ on sys.path)."""
import contextlib
import io
import subprocess
import sys


def run_cli(*args):
    """``python -m fprepro ARGS`` in a subprocess: the CompletedProcess with text stdout/stderr."""
    return subprocess.run([sys.executable, "-m", "fprepro", *map(str, args)], capture_output=True, text=True)


def cli_main(*args) -> subprocess.CompletedProcess:
    """``python -m fprepro ARGS`` as its ``main`` runs it, in this process: the same parser, the same commands and
    the same exit status as :func:`run_cli`, without a new interpreter importing the kit again (seconds each).
    For the bad-input checks; the success path of each command stays a real subprocess."""
    from fprepro.__main__ import main
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main([str(a) for a in args])
        except SystemExit as stop:          # argparse's usage errors exit; the commands' errors return 2
            code = stop.code if isinstance(stop.code, int) else 1
    return subprocess.CompletedProcess(["python", "-m", "fprepro", *map(str, args)], code, out.getvalue(),
                                       err.getvalue())


def gen_1_setup():
    """A short real recording on the generated plan gen_1 (60 frames) with its prepared floorplan and fits, for the
    localization tests."""
    from fprepro.eval.localization import setup_scene
    from fprepro.eval.recording import RouteSpec
    from fprepro.localization.encoder import load_encoder
    from fprepro.localization.localizer import LocalizerConfig
    from fprepro.sim.config import load_environment
    scene = load_environment().scene("gen_1")
    spec = RouteSpec("test/gen_1", scene.source, ((42.0, 154.0), (160.0, 116.0), (332.0, 110.0)),
                     scene.true_meters_per_pixel, scene.clutter, seed=3, max_frames=60)
    return setup_scene(spec, load_encoder(), LocalizerConfig(region_samples=4))
