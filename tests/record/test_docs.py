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
