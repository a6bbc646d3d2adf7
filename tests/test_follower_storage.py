"""The ground station's orders to the follower, kept across a restart (services/usv_follower/storage.py)."""

import pytest

from coopnav.geoframe import TangentPlane
from services.usv_follower import storage
from services.usv_follower.config import FollowerConfig
from services.usv_follower.core import FollowerCore
from services.usv_follower.mavlink_side import UsvMavlink


def follower(cfg: FollowerConfig) -> tuple[FollowerCore, UsvMavlink]:
    core = FollowerCore(cfg)
    return core, UsvMavlink(core, TangentPlane((37.5, 129.5)), None, 2)


def test_orders_and_parameters_round_trip_into_a_fresh_core():
    sent, sent_mav = follower(FollowerConfig())
    sent.set_station((210.0, 120.0))
    sent.armed = False
    assert sent_mav.params.set("FOLLOW_DIST", 25.0) is None and sent_mav.params.set("HDG_D", 3.0) is None
    data = storage.encode(storage.orders(sent, sent_mav.params), "paper-high/seed 7")
    state = storage.decode(data)
    assert state.pop("run_key") == "paper-high/seed 7"
    restarted, mav = follower(FollowerConfig(station_m=(1.0, 2.0)))
    assert storage.restore(restarted, mav.params, state) == [] and mav.params.changes == []
    assert restarted.station == (210.0, 120.0) and restarted.armed is False
    assert restarted.cfg.standoff_m == 25.0 and restarted.heading_pid.kd == 3.0  # the gains retuned too
    sent.set_station(None)  # DO_FOLLOW: the config's station is not what it was told
    storage.restore(restarted, mav.params, storage.decode(storage.encode(storage.orders(sent, sent_mav.params), "k")))
    assert restarted.station is None
    older = {"station": None, "armed": True}  # a file of a follower before parameters: none to set
    assert storage.restore(restarted, mav.params, older) == [] and restarted.armed


def test_the_followers_parameters_are_read_and_set_through_its_mavlink():
    from coopnav.mavlink import MavlinkCodec
    from coopnav.mavlink import mavlink2 as mav2
    from services.usv_follower.params import PARAMS

    core, mav = follower(FollowerConfig())
    gcs = MavlinkCodec(255, 190, None, require_signed=False)
    listed = gcs.parse(mav.on_mavlink(gcs.pack(gcs.mav.param_request_list_encode(2, 0))))
    assert [m.param_id for m in listed] == [p.name for p in PARAMS] and listed[0].param_value == 15.0
    (value,) = gcs.parse(mav.on_mavlink(gcs.pack(gcs.mav.param_set_encode(2, 1, b"SPEED_MAX", 1.5,
                                                                           mav2.MAV_PARAM_TYPE_REAL32))))  # fmt: skip
    assert (value.param_id, value.param_value) == ("SPEED_MAX", 1.5) and core.cfg.max_speed_mps == 1.5
    error, text = gcs.parse(mav.on_mavlink(gcs.pack(gcs.mav.param_set_encode(2, 1, b"USBL_RANGE", 0.0,
                                                                                mav2.MAV_PARAM_TYPE_REAL32))))  # fmt: skip
    assert error.get_type() == "PARAM_ERROR" and text.text == "USBL_RANGE 0: should be greater than 0"
    assert core.cfg.max_range_m == 300.0


def test_a_malformed_state_is_refused():
    with pytest.raises(ValueError, match="north, east"):
        storage.decode(b'{"run_key": "k", "station": [1.0], "armed": true}')
    with pytest.raises(ValueError, match="true or false"):
        storage.decode(b'{"run_key": "k", "station": null, "armed": "yes"}')
    with pytest.raises(KeyError):
        storage.decode(b'{"run_key": "k", "station": null}')
