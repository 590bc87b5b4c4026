#!/usr/bin/python3
"""Prints a Markdown table of first-avalanche angles from run directories (summary.json).

usage: study_table.py RUN_DIR [RUN_DIR ...]   (groups runs by the directory name minus "-sN")
"""
import json
import math
import re
import sys
from collections import defaultdict


def main(argv):
    groups = defaultdict(list)
    for d in argv[1:]:
        try:
            s = json.load(open(d + "/summary.json"))
        except OSError:
            continue
        if not s.get("complete"):
            continue
        key = re.sub(r"-s\d+$", "", d.rstrip("/"))
        groups[key].append(s)
    print("| runs | n | θ_m first (mean ± std) | θ_r first | avalanches per run | values θ_m |")
    print("|---|---|---|---|---|---|")
    for key, runs in sorted(groups.items()):
        tm = [r["theta_m_deg"] for r in runs if r["theta_m_deg"] is not None]
        tr = [r["theta_r_deg"] for r in runs if r["theta_r_deg"] is not None]

        def stat(v):
            if not v:
                return "no avalanche"
            m = sum(v) / len(v)
            sd = math.sqrt(sum((x - m) ** 2 for x in v) / (len(v) - 1)) if len(v) > 1 else 0.0
            return "%.2f ± %.2f" % (m, sd)

        nav = sum(r["n_avalanches"] for r in runs) / len(runs)
        print("| %s | %d | %s | %s | %.1f | %s |" % (key.split("/")[-2] + "/" + key.split("/")[-1],
              len(runs), stat(tm), stat(tr), nav, ", ".join("%.1f" % x for x in tm)))


if __name__ == "__main__":
    main(sys.argv)
