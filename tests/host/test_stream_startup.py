"""A link lost while the stream starts up: a clear error, nothing armed, no half-written log."""

from __future__ import annotations

import pytest
from mamr_host import protocol as P
from mamr_host.link import LinkLost, SilLink
from mamr_host.stream import StreamConfig, Streamer


class _DiesOnFrame(SilLink):
    """The in-process firmware behind a cable that goes at the ``k``-th frame of one kind."""

    def __init__(self, kind: str, k: int) -> None:
        super().__init__()
        self.kind, self.k, self.sent = kind, k, []
        self._reader = P.FrameReader()

    def write(self, data: bytes) -> None:
        for fr in self._reader.feed(data):
            self.sent.append(fr.name)
            if self.sent.count(self.kind) >= self.k:
                raise LinkLost(f"device gone at {self.kind} #{self.k}")
        super().write(data)


@pytest.mark.parametrize("k", [1, 7])
def test_link_lost_while_reading_parameters_is_an_error_that_says_nothing_was_armed(tmp_path, k):
    links: list[_DiesOnFrame] = []

    def factory():
        links.append(_DiesOnFrame("GET_PARAM", k))
        return links[-1]

    log = tmp_path / "run.csv"
    cfg = StreamConfig(port="sil:", source="sim", log_path=str(log), duration=1.0,
                       goal=(2.0, 0.0, 0.0), reconnect_interval=0.05)
    with pytest.raises(LinkLost, match="at startup .*nothing was armed and no log was written"):
        Streamer(cfg, link_factory=factory).run()
    assert len(links) == 1  # no reconnect into a half-started run
    sent = links[0].sent
    assert sent.count("GET_PARAM") == k and "GOAL" in sent  # it died where it was told to
    assert "START" not in sent and "POSE" not in sent  # the robot was never armed nor driven
    assert not log.exists()
