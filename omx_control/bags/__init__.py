"""rosbag2 bags: record (`recorder`, node `omx_recorder`) and analyse (`analyze`, CLI `omx_analyze`).

- `writer`: the pure core of the recorder (no rclpy): `BagWriter` writes serialized CDR messages into a
  rosbag2 bag (MCAP storage, metadata.yaml) with ``rosbags``, closing an MCAP chunk at least every
  ``chunk_period`` s so that a killed recorder loses at most that much; `reindex` recovers such a bag.
- `recorder`: the thin node over `BagWriter` (raw subscriptions, QoS matching each publisher).
- `analyze`: bag → DESIGN §7 indices per step segment (table, JSON, plot), via `omx_control.metrics`.
"""
