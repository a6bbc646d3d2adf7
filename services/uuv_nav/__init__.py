"""UUV navigation: INS EKF, MBES submaps, submap registration, iSAM2 pose graph with USBL factors."""
