"""Library code leaves the matplotlib backend to its user (notebooks keep inline figures)."""

import subprocess
import sys


def test_importing_and_plotting_keeps_the_users_backend(tmp_path):
    code = (
        "import matplotlib; matplotlib.use('svg');"
        "import lfdia_drake.common.plotting as P, lfdia_drake.experiments.ch5_plots, lfdia_drake.mtm.plots;"
        "fig, ax = P.pyplot().subplots(); ax.plot([0, 1]);"
        f"P.save_figure(fig, r'{tmp_path / 'f.png'}');"
        "print(matplotlib.get_backend())"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "svg"
    assert (tmp_path / "f.png").stat().st_size > 0
