"""Writes a study's measured cost into inputs/studies/costs.json (xval.study.COSTS), the one cost figure
that xval study --list, --dry-run, study.json and docs/results/studies.md quote:

    .venv/bin/python inputs/studies/record_costs.py DIR [--load L] [--date YYYY-MM-DD] [--note TEXT]

DIR is a finished study directory (its study.json). The entry holds the core time (the runs' wall times,
one core each), the study's wall time, --workers, the load and the date, per engine the runs and their
shear / compression / core seconds, and the rates fitted to them (xval.study.fit_rates). Rerun it after
a study's sweep or scene changes and review the diff; --load and --date override the record's (records
written before 2026-12-25 carry neither).
"""
import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
from xval import study  # noqa: E402


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("dirs", nargs="+")
    p.add_argument("--load")
    p.add_argument("--date")
    p.add_argument("--note", default="")
    a = p.parse_args(argv)
    doc = json.loads(study.COSTS.read_text()) if study.COSTS.exists() else {}
    doc.setdefault("_about", "one cost figure per study and scale, measured once (inputs/studies/record_costs.py); "
                             "core_s: the runs' wall times (one core each) [s]; wall_s: the study's wall time [s]; "
                             "rates: per engine, start [s], compression [s per disk], shear [s per disk per s of "
                             "shear] fitted to the record (xval.study.fit_rates)")
    for d in a.dirs:
        rec = json.loads((Path(d) / "study.json").read_text())
        e = study.cost_entry(rec, load=a.load, date=a.date, note=a.note)
        doc.setdefault(rec["study"], {})[rec["scale"]] = e
        print(f"{rec['study']} {rec['scale']}: {study.cost_text(rec['study'], rec['scale'], {rec['study']: {rec['scale']: e}})}")
    about = doc.pop("_about")
    out = {"_about": about, **{k: doc[k] for k in sorted(doc)}}
    study.COSTS.write_text(json.dumps(out, indent=1, sort_keys=False) + "\n")


if __name__ == "__main__":
    main()
