"""USV follower: keeps the UUV inside USBL range with LOS guidance + PID (issue #5)."""
