"""The reproduction script (make reproduce) on a tiny run: it writes every table of the doc."""

from __future__ import annotations

from conftest import load_experiment

reproduce = load_experiment("reproduce")

TINY = ["protocol.phase1_rf_updates=3", "protocol.phase1_max_iterations=200",
        "protocol.phase2_iterations=60", "protocol.eval_iterations=30",
        "protocol.checkpoint_every=100"]


def test_reproduce_writes_the_doc_and_keeps_the_discussion(tmp_path):
    doc = tmp_path / "reproduction.md"
    doc.write_text("old tables\n<!-- discussion -->\nhand-written analysis\n")
    reproduce.main(["--seeds", "2", "--out", str(tmp_path / "runs"), "--doc", str(doc),
                    "--study", "fault_F,paper_literal", *TINY])
    text = doc.read_text()
    for heading in ("## The claims of Fig. 4", "## Does learning pay?",
                    "### The navigator's choices, one at a time",
                    "## What decides each claim", "## Sensor fault"):
        assert heading in text
    assert "| baseline |" in text and "| fault_F |" in text and "| paper_literal |" in text
    assert "hand-designed |" in text and "| default | The default config" in text
    assert "seeds 1000..1001" in text
    assert "\\|h\\| > \\|p\\|" in text  # escaped in the tables
    assert text.endswith("<!-- discussion -->\nhand-written analysis\n")
    assert "old tables" not in text
    assert (tmp_path / "figures" / "reproduction_rf_weights.png").exists()


def test_paired_statistics():
    c = reproduce.paired([3.0, 5.0, 4.0, 6.0], [1.0, 2.0, 2.0, 1.0])
    assert c["diff"] == 3.0 and c["lo"] <= 3.0 <= c["hi"] and c["t_p"] < 0.05
    same = reproduce.paired([1.0, 2.0], [1.0, 2.0])
    assert same["diff"] == 0.0 and same["t_p"] != same["t_p"]  # nan: nothing to test
