"""report.json's "operator" and report.md's "Operator commands" from hand-built OperatorCommand events."""

from coopnav.analysis.operator import operator_figures, operator_report, operator_section, operator_summary
from coopnav.schemas import msgs

S = 1_000_000_000


def event(index, command, kind, tries, t_s, acked_s=0.0, result=-1, name=""):
    m = msgs.OperatorCommand(index=index, command=command, vehicle="uuv", path="acoustic", event=kind, tries=tries,
                             acked_ns=round(acked_s * S), result=result, result_name=name)  # fmt: skip
    m.header.stamp_ns = round(t_s * S)
    return m


def test_each_command_reports_its_first_send_its_tries_and_its_answer_or_give_up():
    events = [
        event(0, "pause", "sent", 1, 30.0), event(0, "pause", "sent", 2, 60.0),
        event(0, "pause", "acked", 2, 67.5, 67.5, 0, "MAV_RESULT_ACCEPTED"),
        event(1, "return", "sent", 1, 69.5), event(1, "return", "sent", 2, 99.5), event(1, "return", "gave_up", 2, 129.5),
        event(2, "abort", "sent", 1, 131.5),
    ]  # fmt: skip
    confirmed = operator_report([event(0, "return", "sent", 1, 600.0), event(0, "return", "confirmed", 1, 622.0, 622.0)])
    assert confirmed["commands"][0] == {"index": 0, "command": "return", "vehicle": "uuv", "path": "acoustic",
                                             "sent_s": 600.0, "tries": 1, "result": "CONFIRMED_BY_STATUS",
                                             "acked_s": 622.0, "answer_s": 22.0}  # fmt: skip
    assert operator_section(confirmed)[2] == ("- return through the USV's modem, sent at 600.0 s: confirmed by the UUV's "
                                              "status at 622.0 s, 22.0 s after the first send (1 send).")  # fmt: skip
    rep = operator_report(events)
    pause, ret, abort = rep["commands"]
    assert pause == {"index": 0, "command": "pause", "vehicle": "uuv", "path": "acoustic", "sent_s": 30.0, "tries": 2,
                     "result": "MAV_RESULT_ACCEPTED", "acked_s": 67.5, "answer_s": 37.5}  # fmt: skip
    assert ret["gave_up_s"] == 129.5 and ret["tries"] == 2 and ret["result"] == "" and "acked_s" not in ret
    assert abort["tries"] == 1 and "gave_up_s" not in abort
    lines = operator_section(rep)
    assert lines[2] == ("- pause through the USV's modem, sent at 30.0 s: accepted at 67.5 s, 37.5 s after the first "
                        "send (2 sends).")  # fmt: skip
    assert lines[3] == "- return through the USV's modem, sent at 69.5 s: no answer to 2 sends, given up at 129.5 s."
    assert lines[4] == "- abort through the USV's modem, sent at 131.5 s: unanswered when the recording ends (1 send)."
    assert operator_figures(rep) == {"answer_s": 37.5, "tries": 5 / 3, "unanswered": 2, "delivery_s": None,
                                     "undelivered": None}  # sweep.csv operator_*
    assert operator_summary(rep) == ["operator: pause (acoustic) accepted in 37.5 s (2 sends), return (acoustic) "
                                     "unanswered (2 sends), abort (acoustic) unanswered (1 send)"]  # fmt: skip
    assert operator_report([]) == {} and operator_section({}) == [] and operator_summary({}) == []
    assert operator_figures({}) == dict.fromkeys(("answer_s", "tries", "unanswered", "delivery_s", "undelivered"))


def test_an_upload_the_usv_stored_reports_the_uuvs_verdict_and_its_time():
    took = "UUV took the mission: 7 items, 19 s"
    rep = operator_report([
        event(0, "upload", "sent", 1, 30.0), event(0, "upload", "acked", 1, 31.0, 31.0, 0, "MAV_MISSION_ACCEPTED"),
        event(0, "upload", "delivered", 1, 50.5, 50.5, 0, took),
        event(1, "upload", "sent", 1, 60.0), event(1, "upload", "acked", 1, 61.0, 61.0, 0, "MAV_MISSION_ACCEPTED"),
        event(1, "upload", "gave_up", 1, 961.0),
    ])  # fmt: skip
    first, second = rep["commands"]
    assert (first["verdict"], first["delivered"], first["delivery_s"]) == (took, True, 20.5)
    assert operator_section(rep)[2:4] == [
        f"- upload through the USV's modem, sent at 30.0 s: accepted at 31.0 s, 1.0 s after the first send (1 send); "
        f"then \"{took}\" at 50.5 s, 20.5 s after the send.",
        "- upload through the USV's modem, sent at 60.0 s: accepted at 61.0 s, 1.0 s after the first send (1 send); "
        "no word of its delivery to the UUV, given up at 961.0 s."]  # fmt: skip
    figures = operator_figures(rep)
    assert (figures["delivery_s"], figures["undelivered"]) == (20.5, 1)
    assert operator_summary(rep)[0].startswith("operator: upload (acoustic) accepted in 1.0 s, delivered to the UUV "
                                               "in 20.5 s (1 send)")


def test_the_sweeps_table_and_plot_of_an_operator_metric(tmp_path):
    from coopnav.analysis.sweep_out import markdown, plot_metric

    rows = [{"run_id": f"{link}-{path}", "status": "ok", "seed": 7, "link": link, "path": path,
             "operator_answer_s": answer}
            for link, path, answer in [("ideal", "radio", 0.1), ("ideal", "acoustic", 3.1), ("harsh", "radio", 0.0),
                                       ("harsh", "acoustic", 12.4)]]  # fmt: skip
    text = markdown(rows, "command-latency", "link", "path", [], ["answer_s"])
    assert "## answer_s: mean time from a command's first send to its COMMAND_ACK" in text
    assert "(Operator's commands)" in text
    assert "| harsh | 12.400 ± 0.000 (n=1) | 0.000 ± 0.000 (n=1) |" in text  # path across, acoustic first
    assert plot_metric(rows, "link", "path", [], "answer_s", tmp_path / "a.png") and (tmp_path / "a.png").stat().st_size
