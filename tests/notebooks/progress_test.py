"""A run's progress bar inside a Jupyter kernel: rich draws it as a widget
there when ipywidgets is installed; elsewhere without a terminal, plain lines."""
import sys
import types

import pytest

from bladeseg.sim.progress import Display


def fake_ipython(monkeypatch, shell_class_name):
    shell = type(shell_class_name, (), {})()
    module = types.ModuleType("IPython")
    module.get_ipython = lambda: shell
    monkeypatch.setitem(sys.modules, "IPython", module)


@pytest.fixture
def no_tty(monkeypatch):
    monkeypatch.setattr(sys, "stdout", types.SimpleNamespace(isatty=lambda: False, write=print, flush=lambda: None))


def test_a_jupyter_kernel_with_ipywidgets_gets_the_bar(monkeypatch, no_tty):
    pytest.importorskip("ipywidgets")
    fake_ipython(monkeypatch, "ZMQInteractiveShell")
    assert Display(None, console=True).rich
    assert not Display(False, console=True).rich      # progress=False is still obeyed
    assert not Display(None, console=False).rich


def test_no_bar_without_a_kernel_or_without_ipywidgets(monkeypatch, no_tty):
    monkeypatch.delitem(sys.modules, "IPython", raising=False)
    assert not Display(None, console=True).rich        # a script without a terminal
    fake_ipython(monkeypatch, "TerminalInteractiveShell")
    assert not Display(None, console=True).rich        # IPython in a pipe: no widgets to draw in
    fake_ipython(monkeypatch, "ZMQInteractiveShell")
    monkeypatch.setitem(sys.modules, "ipywidgets", None)  # not installed: rich would only warn
    assert not Display(None, console=True).rich


def test_in_jupyter_the_bar_has_no_refresh_thread(monkeypatch, no_tty):
    """A refresh thread draws inside rich's output widget; a frame displayed by the run
    while it is in there would land in the progress widget (seen as a missing watcher frame
    under load). In Jupyter the bar is redrawn by the run's own updates only."""
    pytest.importorskip("ipywidgets")
    fake_ipython(monkeypatch, "ZMQInteractiveShell")
    display = Display(None, console=True)
    monkeypatch.setattr(display, "jupyter", True)
    from rich.progress import Progress
    made = {}

    def start(self):
        made["progress"] = self  # not started: no widget needed for this check
    monkeypatch.setattr(Progress, "start", start)
    with display:
        assert made["progress"].live.auto_refresh is False
