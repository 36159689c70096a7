"""A file system error while a study draws its report (the disk full under a figure, a
read-only folder) is one line naming the file or OUT, never the bare "No space left on
device", and leaves no staging folder behind."""

import errno
import os
import textwrap

import matplotlib.figure
import pytest
from test_faults import SPEC

from jaxquad.errors import ConfigError
from jaxquad.runs.sweep import run_sweep
from jaxquad.spec.sweep import load_spec
from jaxquad.store.manifest import STAGING


@pytest.mark.parametrize("err", [errno.ENOSPC, errno.EROFS])
def test_a_full_disk_while_the_report_is_drawn_names_the_folder(tmp_path, monkeypatch, err):
    path = tmp_path / "faults.toml"
    path.write_text(textwrap.dedent(SPEC))
    spec = load_spec(str(path))

    def full(self, *args, **kwargs):  # as a write() fails: an OSError without a file name
        raise OSError(err, os.strerror(err))

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", full)
    out = tmp_path / "o"
    with pytest.raises(ConfigError) as exc:
        run_sweep(spec, out=str(out), devices=1, progress=False, report=True)
    message = str(exc.value)
    assert "\n" not in message and os.strerror(err) in message
    assert str(out) in message  # the folder the report was being written into
    assert not [n for n in os.listdir(out) if n.startswith(STAGING)]
