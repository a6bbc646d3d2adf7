"""The ground station's orders to the follower, kept across a restart (services/usv_follower/storage.py)."""

import pytest

from services.usv_follower import storage
from services.usv_follower.config import FollowerConfig
from services.usv_follower.core import FollowerCore


def test_orders_round_trip_into_a_fresh_core():
    sent = FollowerCore(FollowerConfig())
    sent.set_station((210.0, 120.0))
    sent.armed = False
    data = storage.encode(storage.orders(sent), "paper-high/seed 7")
    state = storage.decode(data)
    assert state.pop("run_key") == "paper-high/seed 7"
    restarted = FollowerCore(FollowerConfig(station_m=(1.0, 2.0)))
    storage.restore(restarted, state)
    assert restarted.station == (210.0, 120.0) and restarted.armed is False
    sent.set_station(None)  # DO_FOLLOW: the config's station is not what it was told
    storage.restore(restarted, storage.decode(storage.encode(storage.orders(sent), "k")))
    assert restarted.station is None


def test_a_malformed_state_is_refused():
    with pytest.raises(ValueError, match="north, east"):
        storage.decode(b'{"run_key": "k", "station": [1.0], "armed": true}')
    with pytest.raises(ValueError, match="true or false"):
        storage.decode(b'{"run_key": "k", "station": null, "armed": "yes"}')
    with pytest.raises(KeyError):
        storage.decode(b'{"run_key": "k", "station": null}')
