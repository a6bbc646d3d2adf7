"""What the scripted operator's commands did (sys/operator/commands, services/gcs_operator): when each was
first sent, how many sends it took, when and how the UUV answered.

report.json's "operator": {"commands": [{"index", "command", "vehicle", "path", "sent_s" (its first send), "tries",
"result" (MAV_RESULT_* name, CONFIRMED_BY_STATUS when the UUV's status packet showed it taken; "" if given up),
"acked_s" (when the answer reached the operator), "answer_s"
(acked_s - sent_s), "gave_up_s"; an upload the USV's relay stored for the UUV: "verdict" (the relay's word on it),
"delivered" (whether the UUV took it), "delivered_s", "delivery_s" (delivered_s - sent_s)}]} ({} without an
operator); report.md's "Operator commands" section.
"""

from __future__ import annotations

PATHS = {"acoustic": "through the USV's modem", "radio": "by radio"}
CONFIRMED = "CONFIRMED_BY_STATUS"  # report.json result of a command the UUV's status packet showed taken


def _said(result: str) -> str:
    if result == CONFIRMED:
        return "confirmed by the UUV's status"
    return result.removeprefix("MAV_RESULT_").removeprefix("MAV_MISSION_").lower()


def operator_report(events: list) -> dict:
    """events: the recording's OperatorCommand messages, in log order."""
    commands: dict[int, dict] = {}
    for e in events:
        c = commands.setdefault(e.index, {"index": e.index, "command": e.command, "vehicle": e.vehicle or "uuv",
                                          "path": e.path, "sent_s": None, "tries": 0, "result": ""})  # fmt: skip
        t_s = e.header.stamp_ns / 1e9
        if e.event == "sent":
            c["sent_s"] = c["sent_s"] if c["sent_s"] is not None else t_s  # the first send's
            c["tries"] = max(c["tries"], e.tries)
        elif e.event in ("acked", "confirmed"):  # confirmed: by the UUV's status packet, its ACK lost or late
            result = (e.result_name or str(e.result)) if e.event == "acked" else CONFIRMED
            c.update(result=result, acked_s=e.acked_ns / 1e9, tries=e.tries)
            if c["sent_s"] is not None:
                c["answer_s"] = c["acked_s"] - c["sent_s"]
        elif e.event in ("delivered", "undelivered"):  # the relay's word on an upload it stored
            c.update(verdict=e.result_name, delivered=e.event == "delivered", delivered_s=e.acked_ns / 1e9)
            if c["sent_s"] is not None:
                c["delivery_s"] = c["delivered_s"] - c["sent_s"]
        elif e.event == "gave_up":
            c["gave_up_s"] = t_s
    return {"commands": [commands[i] for i in sorted(commands)]} if commands else {}


def operator_figures(operator: dict) -> dict:
    """sweep.csv's operator_* (sweep_def.OPERATOR_METRICS) of report.json's "operator"; None without commands."""
    commands = operator.get("commands", [])
    answered = [c["answer_s"] for c in commands if "answer_s" in c]
    stored = [c for c in commands if c["command"] == "upload" and c.get("result") == "MAV_MISSION_ACCEPTED"
              and c["path"] == "acoustic"]  # fmt: skip
    delivered = [c["delivery_s"] for c in stored if c.get("delivered")]
    return {
        "answer_s": sum(answered) / len(answered) if answered else None,
        "tries": sum(c["tries"] for c in commands) / len(commands) if commands else None,
        "unanswered": len(commands) - len(answered) if commands else None,
        "delivery_s": sum(delivered) / len(delivered) if delivered else None,
        "undelivered": len(stored) - len(delivered) if stored else None,
    }


def operator_summary(operator: dict) -> list[str]:
    """`coopnav up`'s summary line of the operator's commands ([] without any)."""
    def one(c: dict) -> str:
        said = f"{_said(c['result'])} in {c['answer_s']:.1f} s" if "answer_s" in c else "unanswered"
        if "verdict" in c:
            said += f", {'delivered' if c['delivered'] else 'not delivered'} to the UUV in {c['delivery_s']:.1f} s"
        return f"{c['command']} ({c['path']}) {said} ({_sends(c['tries'])})"

    commands = operator.get("commands", [])
    return ["operator: " + ", ".join(one(c) for c in commands)] if commands else []


def _sends(n: int) -> str:
    return f"{n} send{'s' if n != 1 else ''}"


def operator_section(operator: dict) -> list[str]:
    """report.md's "Operator commands": one line per command."""
    if not operator.get("commands"):
        return []
    out = ["## Operator commands", ""]
    for c in operator["commands"]:
        line = f"- {c['command']} {PATHS.get(c['path'], c['path'])}, sent at {c['sent_s']:.1f} s"
        if "acked_s" in c:
            line += (f": {_said(c['result'])} at {c['acked_s']:.1f} s, "
                     f"{c['answer_s']:.1f} s after the first send ({_sends(c['tries'])})")
            if "verdict" in c:
                line += f"; then \"{c['verdict']}\" at {c['delivered_s']:.1f} s, {c['delivery_s']:.1f} s after the send"
            elif "gave_up_s" in c:  # stored by the USV, no word of its delivery
                line += f"; no word of its delivery to the UUV, given up at {c['gave_up_s']:.1f} s"
        elif "gave_up_s" in c:
            line += f": no answer to {_sends(c['tries'])}, given up at {c['gave_up_s']:.1f} s"
        else:
            line += f": unanswered when the recording ends ({_sends(c['tries'])})"
        out.append(line + ".")
    return [*out, ""]
