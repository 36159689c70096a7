"""The Dask dashboard's address that ``--executor dask`` prints serves its pages: with the
``[dask]`` extra (bokeh included) a local cluster's ``/status`` answers 200 and the printed
line carries no "needs bokeh" note. Without bokeh the scheduler serves no dashboard pages,
so the test is skipped rather than failed."""

import re
import urllib.error
import urllib.request

import pytest

pytest.importorskip("bokeh")
distributed = pytest.importorskip("distributed")

from jaxquad.runs.dask_executor import dashboard  # noqa: E402


def _get(url: str) -> tuple[int, str]:
    try:
        with urllib.request.urlopen(url, timeout=30) as response:
            return response.status, response.read().decode("utf-8", "replace")
    except urllib.error.HTTPError as error:
        return error.code, ""


def test_the_printed_dashboard_address_serves_the_status_page():
    with (
        distributed.LocalCluster(
            n_workers=1, threads_per_worker=1, processes=False, dashboard_address=":0"
        ) as cluster,
        distributed.Client(cluster) as client,
    ):
        line = dashboard(client)
        assert "needs bokeh" not in line
        match = re.search(r"dashboard at (http://\S+)", line)
        assert match, line
        status_url = match.group(1)
        assert status_url.endswith("/status")
        code, page = _get(status_url)
        assert code == 200
        # the page is bokeh's document, not an empty 200 from another handler
        assert "bokeh" in page.lower()
        # and a page that does not exist is refused: the 200 above is the server's answer
        missing, _ = _get(status_url.rsplit("/", 1)[0] + "/no-such-page-here")
        assert missing == 404
