# Default parameters of wsn_ranging_driver's ranging_driver node (units in the names' descriptions:
# `ranging_driver --help`). Use: ranging_driver --ros-args --params-file ranging_driver.yaml
ranging_driver:
  ros__parameters:
    port: /dev/ttyUSB0          # device path or pyserial URL (socket://host:port, rfc2217://, loop://)
    baud: 115200                # baud
    dialect: rtb                # rtb | dwm1001 | nlink
    tag_id: tag_1               # topic tag id for dwm1001 (its lines carry no tag address)
    tag_prefix: tag_            # rtb/nlink: tags/<tag_prefix><address>/ranges
    anchor_frame_prefix: anchor_  # header.frame_id = <prefix><anchor address>
    anchors_frame: map          # frame_id of the anchor markers
    range_sigma: 0.1            # m, used where the dialect reports no quality (dwm1001)
    use_quality: true           # map RTB DQF / LinkTrack RSSI gap to the variance
    quality_sigma_best: 0.05    # m at best quality
    quality_sigma_worst: 1.0    # m at worst quality
    nlink_los_gap_db: 6.0       # dB, rx_rssi - fp_rssi at or below which quality is best
    nlink_nlos_gap_db: 10.0     # dB, gap at or above which quality is worst
    min_range: 0.0              # m
    max_range: 100.0            # m
    reconnect_backoff_max: 2.0  # s, at most 2
    diagnostics_period: 1.0     # s
