"""The reproduction script (make reproduce) on a tiny run: it writes every table of the doc."""

from __future__ import annotations

from conftest import load_experiment

reproduce = load_experiment("reproduce")

TINY = ["protocol.phase1_rf_updates=3", "protocol.phase1_max_iterations=200",
        "protocol.phase2_iterations=60", "protocol.eval_iterations=30",
        "protocol.checkpoint_every=100", "eval.iterations=40", "eval.starts=1",
        "eval.layouts=2", "eval.arenas=[heldout_easy]"]


def test_reproduce_writes_the_doc_and_keeps_the_discussion(tmp_path):
    doc = tmp_path / "reproduction.md"
    doc.write_text("old tables\n<!-- discussion -->\nhand-written analysis\n")
    reproduce.main(["--seeds", "3", "--study-seeds", "2", "--out", str(tmp_path / "runs"),
                    "--doc", str(doc), "--study", "fault_F,paper_literal", *TINY])
    text = doc.read_text()
    for heading in ("## The claims of Fig. 4", "## Does learning pay?",
                    "### The navigator's choices, one at a time",
                    "## What decides each claim", "## Sensor fault"):
        assert heading in text
    assert "| baseline |" in text and "| fault_F |" in text and "| paper_literal |" in text
    assert "**Primary endpoint** (declared before any table)" in text
    assert text.index("Primary endpoint") < text.index("| claim (Fig. 4)")
    assert "Holm p" in text and "TOST p" in text and "Wilson" in text and "IQM" in text
    assert "seeds 1000..1002" in text
    assert "\\|h\\| > \\|p\\|" in text  # escaped in the tables
    assert text.endswith("<!-- discussion -->\nhand-written analysis\n")
    assert "old tables" not in text
    assert (tmp_path / "figures" / "reproduction_rf_weights.png").exists()
