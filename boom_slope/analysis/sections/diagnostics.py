"""/diagnostics: each task's worst level, its non-OK episodes, and a task that fell silent before the end."""
from __future__ import annotations

from boom_slope.analysis.context import RunContext

LEVELS = {0: "OK", 1: "WARN", 2: "ERROR", 3: "STALE"}  # diagnostic_msgs/DiagnosticStatus levels
DIAGNOSTIC_SILENCE = 3.5  # s without a status from a task (published at 1 Hz) before the end: it stopped


def diagnostics(ctx: RunContext, out: dict) -> None:
    run = ctx.run
    if not run.diagnostics:
        ctx.skip("diagnostics", f"{ctx.topic('diagnostics')} is not in the bag (or empty)")
        out["diagnostics"] = {"episodes": [], "worst": {}}
        return
    end = ctx.record[1]
    by_name: dict[str, list] = {}
    for d in run.diagnostics:
        by_name.setdefault(d.name, []).append(d)
    episodes, worst = [], {}
    for name, items in by_name.items():
        worst[name] = LEVELS.get(max(d.level for d in items), str(max(d.level for d in items)))
        current = None
        for d in items:
            if d.level != 0 and (current is None or current["level"] != LEVELS.get(d.level, str(d.level))):
                if current is not None:
                    current["end"] = d.time
                current = {"name": name, "level": LEVELS.get(d.level, str(d.level)), "message": d.message,
                           "start": d.time, "end": None}
                episodes.append(current)
            elif d.level == 0 and current is not None:
                current["end"] = d.time
                current = None
        last = items[-1].time
        if end - last > DIAGNOSTIC_SILENCE:
            episodes.append({"name": name, "level": "SILENT", "start": last, "end": None,
                             "message": f"no status after t = {last:.1f} s ({end - last:.1f} s before the end "
                                        "of the record): the node stopped or lost its link"})
            worst[name] = "SILENT" if worst[name] == "OK" else worst[name] + ", then SILENT"
    episodes.sort(key=lambda e: e["start"])
    out["diagnostics"] = {"episodes": ctx.capped("diagnostic episodes", episodes), "worst": worst,
                          "episode_count": len(episodes)}
