"""MAVLink gateway: both vehicles' Zenoh MAVLink streams <-> UDP for QGroundControl (issue #5)."""
