from pathlib import Path

from hexotica.record.schemas import TOPICS

DOC = Path(__file__).parents[2] / "docs" / "recording.md"


def test_the_topic_table_in_the_docs_is_the_recorders() -> None:
    text = DOC.read_text()
    section = text[text.index("## Topics"):]
    section = section[:section.index("\n## ", 1)]
    rows = [line for line in section.splitlines() if line.startswith("| `/")]
    documented = {row.split("|")[1].strip(" `"): row.split("|")[2].strip(" `") for row in rows}
    assert documented == {t.name: t.type for t in TOPICS}


def test_the_counts_in_the_docs_are_what_a_10_s_walk_records(tmp_path: Path) -> None:
    import re

    from hexotica.cli import main
    from hexotica.record import read_recording

    text = DOC.read_text()
    said = text[text.index("What `hexotica walk --seconds 10 --record run.mcap` writes"):]
    said = said[:said.index("| `/hexotica/errors`")]

    def number(pattern: str) -> int:
        found = re.search(pattern, said)
        assert found is not None, pattern
        return int(found[1])

    snapshots = number(r"(\d+) snapshots \(one per")
    transactions = number(r"and (\d+) transactions\.")
    each = number(r"\| (\d+) each \|")
    m = re.search(r"\| (\d+): the master's (\d+) requests less the (\d+) made before", said)
    assert m is not None
    path = tmp_path / "run.mcap"
    assert main(["walk", "--seconds", "10", "--record", str(path),
                 "--plot", str(tmp_path / "w.png")]) == 0
    rec = read_recording(path)
    assert len(rec.snapshots) == snapshots == each == rec.messages["/hexotica/state"]
    assert len(rec.transactions) == transactions == int(m[1])
    assert rec.summary["bus"]["requests"] == int(m[2])
    assert rec.run["bus_at_start"]["requests"] == int(m[3])
    assert transactions == int(m[2]) - int(m[3]) + rec.summary["bus"]["broadcasts"]
    assert rec.messages["/tf_static"] == rec.messages["/robot_description"] == 1
