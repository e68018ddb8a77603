"""Time plots say their time base: mission time (0 at the handover) when the run has one, log time else."""

from pathlib import Path

from test_review_dialect import write_run

from flock_mav.review import plots
from flock_mav.review.analyze import review
from flock_mav.review.load import load_runs, set_handover


def _xlabels(fig):
    return [ax.get_xlabel() for ax in fig.axes if ax.get_xlabel()]


def test_time_plots_show_mission_time_from_the_handover(tmp_path: Path) -> None:
    record = load_runs([write_run(tmp_path / "run")])[0]
    plain = review(record)
    fig = plots.separation(plain)
    assert fig is not None and _xlabels(fig) == ["log t (s), 0 at the first record"]
    set_handover(record, 2.0 - (record.sim_epoch_s or 0.0))  # the handover at record t = 2 s
    with_handover = review(record)
    for build in (plots.separation, plots.detection_timeline):
        fig = build(with_handover)
        assert fig is not None
        ax = next(a for a in fig.axes if a.get_xlabel())
        assert ax.get_xlabel().startswith("mission t (s), 0 at the handover")
        assert ax.xaxis.get_major_formatter()(5.0, 0) == "3"  # record t 5 s is mission t 3 s


def test_the_verdicts_crash_times_are_mission_times(tmp_path: Path) -> None:
    from flock_mav.review.verdict import _subtitle

    record = load_runs([write_run(tmp_path / "run")])[0]
    crash_t = record.crashes[0].t
    assert f"at {crash_t:.4g} s" in _subtitle(record)  # no handover: log time
    set_handover(record, 2.0 - (record.sim_epoch_s or 0.0))
    assert f"at mission t = {crash_t - 2.0:.4g} s" in _subtitle(record)
