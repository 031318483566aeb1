"""VTONShoes training: dataset reading, the networks of the paper, training, ONNX export."""


def write_summary(out_dir, **facts):
    """OUT/summary.json: what was trained, on what, how well -- read by model_card.py."""
    import datetime
    import json
    import os
    facts.setdefault("date", datetime.date.today().isoformat())
    with open(os.path.join(out_dir, "summary.json"), "w") as f:
        json.dump(facts, f, indent=2)
