"""TOML config -> typed, validated settings.

Every field is declared once below with its default, unit, allowed range and a one-line
doc; the loader, `grip config check`, `grip config show` and the shipped example
(examples/grip.toml) all come from these declarations. Every problem is reported with its
key path, the bad value and what was expected; loading never stops at the first one.
"""
from __future__ import annotations

import dataclasses
import math
import os
import re
import sys
from dataclasses import dataclass, field
from typing import Any, Dict, List, Optional, Tuple, Union, get_type_hints

try:  # Python 3.11+
    import tomllib as _toml  # novm (tomli fallback below)
except ImportError:  # pragma: no cover - Python 3.8 .. 3.10 (Jetson Nano images)
    import tomli as _toml  # type: ignore[no-redef]


def _f(default: Any, doc: str, *, lo: Optional[float] = None, hi: Optional[float] = None,
       choices: Optional[Tuple[Any, ...]] = None, unit: str = "") -> Any:
    meta = {"doc": doc, "lo": lo, "hi": hi, "choices": choices, "unit": unit}
    if isinstance(default, list):
        return field(default_factory=lambda d=default: list(d), metadata=meta)
    return field(default=default, metadata=meta)


def _section(cls: type, doc: str) -> Any:
    return field(default_factory=cls, metadata={"doc": doc})


# --- hardware -------------------------------------------------------------------------

@dataclass
class LidarConfig:
    port: str = _f("/dev/ttyUSB0", "serial device of the RPLIDAR A1 (CP2102 adapter)")
    baudrate: int = _f(115200, "RPLIDAR A1 baud rate", choices=(115200, 256000))
    timeout: float = _f(1.0, "serial read timeout", lo=0.05, hi=10.0, unit="s")
    mount_x: float = _f(0.0, "LiDAR centre ahead of the robot centre", lo=-0.5, hi=0.5, unit="m")
    mount_y: float = _f(0.0, "LiDAR centre left of the robot centre", lo=-0.5, hi=0.5, unit="m")
    mount_z: float = _f(0.18, "height of the scan plane above the floor", lo=0.0, hi=1.0, unit="m")
    mount_yaw_deg: float = _f(180.0, "LiDAR zero angle relative to robot forward (CCW)",
                              lo=-180.0, hi=360.0, unit="deg")
    range_min: float = _f(0.15, "shortest range trusted", lo=0.0, hi=1.0, unit="m")
    range_max: float = _f(12.0, "longest range trusted", lo=1.0, hi=40.0, unit="m")
    reconnect_s: float = _f(0.5, "wait between attempts to reopen a lost LiDAR port",
                            lo=0.05, hi=30.0, unit="s")
    stall_timeout_s: float = _f(3.0, "a LiDAR silent this long is treated as unplugged",
                                lo=0.5, hi=60.0, unit="s")


@dataclass
class Rp2040Config:
    port: str = _f("/dev/ttyACM0", "USB serial device of the RP2040 motor board")
    baudrate: int = _f(115200, "serial baud rate (ignored by USB CDC, used by UART)",
                       lo=9600, hi=3000000)
    heartbeat_s: float = _f(0.1, "heartbeat period while connected", lo=0.01, hi=1.0, unit="s")
    ack_timeout_s: float = _f(0.25, "wait for an acknowledgement before resending",
                              lo=0.01, hi=5.0, unit="s")
    retries: int = _f(3, "resends of an unacknowledged command before giving up", lo=0, hi=20)
    motion_timeout_s: float = _f(10.0, "longest a primitive may take to complete",
                                 lo=0.5, hi=120.0, unit="s")
    reconnect_s: float = _f(0.5, "pause between attempts to reopen a vanished port",
                            lo=0.05, hi=30.0, unit="s")


@dataclass
class ImuConfig:
    i2c_bus: int = _f(1, "I2C bus number (/dev/i2c-N); the Jetson Nano's pins 3/5 are bus 1",
                      lo=0, hi=63)
    address: int = _f(0x68, "MPU-9250 I2C address (0x68, or 0x69 with AD0 high)",
                      choices=(0x68, 0x69))
    rate_hz: float = _f(100.0, "sample rate: 1 kHz / (1 + SMPLRT_DIV), SMPLRT_DIV 0..255, "
                        "so 3.91 Hz at the least", lo=3.91, hi=1000.0, unit="Hz")
    gyro_range_dps: int = _f(500, "gyro full-scale range", choices=(250, 500, 1000, 2000),
                             unit="deg/s")
    accel_range_g: int = _f(4, "accelerometer full-scale range", choices=(2, 4, 8, 16), unit="g")
    dlpf_hz: int = _f(41, "digital low-pass filter bandwidth",
                      choices=(5, 10, 20, 41, 92, 184, 250), unit="Hz")
    calibration_s: float = _f(2.0, "still time for gyro bias calibration at start",
                              lo=0.0, hi=30.0, unit="s")
    i2c_retries: int = _f(2, "resends of a failed I2C transaction before the IMU is degraded",
                          lo=0, hi=10)


@dataclass
class CameraConfig:
    source: str = _f("csi", "csi (IMX219 via nvarguscamerasrc), v4l2, file, or sim",
                     choices=("csi", "v4l2", "file", "sim"))
    device: str = _f("/dev/video0", "V4L2 node or video file path (source v4l2 / file)")
    sensor_id: int = _f(0, "CSI sensor id for nvarguscamerasrc", lo=0, hi=7)
    width: int = _f(640, "frame width delivered to the runtime", lo=32, hi=4096, unit="px")
    height: int = _f(480, "frame height delivered to the runtime", lo=32, hi=4096, unit="px")
    fps: float = _f(15.0, "frame rate", lo=0.5, hi=120.0, unit="Hz")
    flip: int = _f(0, "nvvidconv flip-method (0 none, 2 rotate 180)", lo=0, hi=7)
    csi_transport: str = _f("auto", "csi frames via a gst-launch pipe, OpenCV's GStreamer "
                            "backend, or auto (OpenCV when built with GStreamer)",
                            choices=("auto", "pipe", "opencv"))
    restart_backoff_s: float = _f(1.0, "wait before restarting a dead camera pipeline",
                                  lo=0.05, hi=60.0, unit="s")


@dataclass
class HardwareConfig:
    backend: str = _f("jetbot", "jetbot: real devices; sim: the drivers open the desktop fakes",
                      choices=("jetbot", "sim"))
    lidar: LidarConfig = _section(LidarConfig, "RPLIDAR A1")
    rp2040: Rp2040Config = _section(Rp2040Config, "RP2040 motor board link")
    imu: ImuConfig = _section(ImuConfig, "MPU-9250 IMU")
    camera: CameraConfig = _section(CameraConfig, "IMX219 camera")


# --- robot geometry -------------------------------------------------------------------

@dataclass
class CameraGeometry:
    fx: float = _f(530.0, "focal length x at the configured width", lo=1.0, hi=1e5, unit="px")
    fy: float = _f(530.0, "focal length y at the configured height", lo=1.0, hi=1e5, unit="px")
    cx: float = _f(320.0, "principal point x", lo=0.0, hi=1e4, unit="px")
    cy: float = _f(240.0, "principal point y", lo=0.0, hi=1e4, unit="px")
    x: float = _f(0.05, "camera ahead of the robot centre", lo=-0.5, hi=0.5, unit="m")
    y: float = _f(0.0, "camera left of the robot centre", lo=-0.5, hi=0.5, unit="m")
    z: float = _f(0.12, "camera height above the floor", lo=0.0, hi=2.0, unit="m")
    yaw_deg: float = _f(0.0, "camera yaw relative to robot forward (CCW)", lo=-180.0, hi=180.0,
                        unit="deg")
    pitch_deg: float = _f(0.0, "camera pitch, positive looks down", lo=-90.0, hi=90.0,
                          unit="deg")
    max_range: float = _f(4.0, "farthest distance at which detections are trusted",
                          lo=0.2, hi=20.0, unit="m")


@dataclass
class RobotConfig:
    radius: float = _f(0.10, "footprint radius used for inflation and collisions",
                       lo=0.02, hi=1.0, unit="m")
    wheel_base: float = _f(0.12, "distance between the wheel contact points", lo=0.02, hi=1.0,
                           unit="m")
    wheel_radius: float = _f(0.0325, "wheel radius", lo=0.005, hi=0.5, unit="m")
    camera: CameraGeometry = _section(CameraGeometry, "camera intrinsics and extrinsics")


# --- core -----------------------------------------------------------------------------

@dataclass
class MappingConfig:
    resolution: float = _f(0.05, "grid cell size", lo=0.01, hi=0.5, unit="m")
    size: float = _f(20.0, "initial side of the square grid (it grows when left)",
                     lo=1.0, hi=200.0, unit="m")
    l_occ: float = _f(0.85, "log-odds added at a beam's hit", lo=0.01, hi=10.0)
    l_free: float = _f(-0.4, "log-odds added along a beam", lo=-10.0, hi=-0.01)
    l_min: float = _f(-4.0, "log-odds clamp low", lo=-50.0, hi=-0.1)
    l_max: float = _f(4.0, "log-odds clamp high", lo=0.1, hi=50.0)
    occupied_threshold: float = _f(0.65, "probability above which a cell is occupied",
                                   lo=0.5, hi=0.99)
    free_threshold: float = _f(0.35, "probability below which a cell is free", lo=0.01, hi=0.5)
    decay_half_life_s: float = _f(120.0, "half-life of unrefreshed evidence (0 disables decay)",
                                  lo=0.0, hi=1e6, unit="s")
    inflation_radius: float = _f(0.12, "obstacle inflation (robot radius plus margin)",
                                 lo=0.0, hi=2.0, unit="m")
    scan_matching: bool = _f(True, "correct odometry drift by matching scans to the map")
    max_size: float = _f(60.0, "largest side the grid may grow to (beams beyond are clipped)",
                         lo=1.0, hi=500.0, unit="m")
    max_clear_range: float = _f(6.0, "how far a beam whose return lies beyond the LiDAR's "
                                "range_max clears free space", lo=0.0, hi=40.0, unit="m")
    no_return_clear: float = _f(0.0, "how far a beam with no return (RPLIDAR distance 0: open "
                                "space, or a dropout, dark surface or too-close wall) clears; "
                                "0 clears nothing. Never within range_min, never through an "
                                "occupied cell (see runtime/mapping/raycast.py)",
                                lo=0.0, hi=40.0, unit="m")
    no_return_window_deg: float = _f(5.0, "a no-return beam clears only if no beam within this "
                                     "angle on either side has a return", lo=0.5, hi=45.0,
                                     unit="deg")
    cost_falloff: float = _f(0.20, "width of the soft cost band outside the inflation radius",
                             lo=0.0, hi=2.0, unit="m")
    cost_scale: float = _f(3.0, "extra cost multiplier at the inner edge of the soft band",
                           lo=0.0, hi=100.0)
    plan_through_unknown: bool = _f(False, "let planners cross unknown cells (else impassable)")
    unknown_cost: float = _f(3.0, "cost multiplier of an unknown cell when planning through it",
                             lo=1.0, hi=100.0)
    frontier_min_cells: int = _f(5, "smallest frontier region reported", lo=1, hi=100000)
    match_window_xy: float = _f(0.25, "scan matcher search half-width in x and y",
                                lo=0.0, hi=2.0, unit="m")
    match_window_deg: float = _f(10.0, "scan matcher search half-width in heading",
                                 lo=0.0, hi=90.0, unit="deg")
    match_min_score: float = _f(0.55, "mean hit likelihood below which a match is rejected",
                                lo=0.0, hi=1.0)
    match_sigma: float = _f(0.05, "std. dev. of the scan matcher's likelihood field",
                            lo=0.005, hi=1.0, unit="m")


@dataclass
class PerceptionConfig:
    model_path: str = _f("models/yolov8n.onnx", "YOLOv8 ONNX model (see models/README.md)")
    labels_path: str = _f("models/coco.names", "class names, one per line (overrides metadata)")
    input_size: int = _f(640, "square network input", choices=(160, 224, 256, 320, 416, 480,
                                                               512, 640, 960, 1280), unit="px")
    conf_threshold: float = _f(0.35, "minimum detection confidence", lo=0.0, hi=1.0)
    iou_threshold: float = _f(0.45, "NMS IoU threshold", lo=0.0, hi=1.0)
    max_detections: int = _f(300, "detections kept per frame (Ultralytics' max_det)",
                             lo=1, hi=1000)
    providers: List[str] = _f(["TensorrtExecutionProvider", "CUDAExecutionProvider",
                               "CPUExecutionProvider"],
                              "onnxruntime providers in order of preference")
    embeddings_path: str = _f("models/label_embeddings.npz",
                              "precomputed label embeddings for semantic similarity")
    threads: int = _f(0, "onnxruntime intra-op threads (0: onnxruntime's default)",
                      lo=0, hi=64)
    trt_fp16: bool = _f(True, "TensorRT provider: build FP16 engines")
    trt_cache_dir: str = _f("models/trt_cache", "TensorRT provider: engine cache directory "
                            "(the first start builds the engine, later starts reuse it)")
    window_fraction: float = _f(0.6, "central fraction of the box width: a LiDAR cluster "
                                "with returns there (or on both sides of the centre) is "
                                "the object, not an occluder at the box edge",
                                lo=0.05, hi=1.0)
    cluster_gap: float = _f(0.15, "range jump that separates the object's beams from "
                            "background beams", lo=0.02, hi=2.0, unit="m")
    min_beams: int = _f(2, "LiDAR returns needed inside the window to trust its range",
                        lo=1, hi=50)
    sigma_range_frac: float = _f(0.03, "range uncertainty per metre (LiDAR noise, the "
                                 "surface hit instead of the centre)", lo=0.0, hi=1.0)
    sigma_min: float = _f(0.05, "uncertainty floor of a localised object", lo=0.0, hi=2.0,
                          unit="m")
    sigma_bearing_deg: float = _f(1.5, "bearing uncertainty of a box centre on the optical "
                                  "axis (calibration, box jitter)", lo=0.0, hi=30.0,
                                  unit="deg")
    sigma_bearing_edge_deg: float = _f(4.0, "extra bearing uncertainty at the image edge "
                                       "(lens distortion, yaw calibration)",
                                       lo=0.0, hi=45.0, unit="deg")
    box_fallback: bool = _f(True, "without a LiDAR return, range from the box's bottom on "
                            "the floor or its height and the label's typical size")
    sigma_box_edge_frac: float = _f(0.03, "box edge noise as a fraction of the box height "
                                    "(1 sigma; the detector's jitter)", lo=0.0, hi=0.5)
    max_sigma: float = _f(0.8, "a localised object less certain than this (1 sigma) is "
                          "not reported: a position that may be 1.6 m off misleads more "
                          "than none", lo=0.05, hi=10.0, unit="m")


@dataclass
class PlanningConfig:
    planner: str = _f("dstar", "dstar (incremental D* Lite) or astar", choices=("dstar", "astar"))
    kg_path: str = _f("models/cooccurrence.json", "co-occurrence knowledge graph file")
    relay_max_hops: int = _f(3, "most relay objects in a chain", lo=0, hi=8)
    relay_top_k: int = _f(5, "alternative chains kept for replanning", lo=1, hi=50)
    reachable_epsilon: float = _f(0.5, "epsilon of Reachable(o): free cell within this of an anchor",
                                  lo=0.05, hi=5.0, unit="m")
    anchor_min_confidence: float = _f(0.3, "scene-graph confidence for grounding an anchor",
                                      lo=0.0, hi=1.0)
    relay_hop_penalty: float = _f(0.0, "subtracted per chain edge from the paper's summed "
                                  "weights (0 = the paper's objective, which favours more hops)",
                                  lo=0.0, hi=1.0)
    redundancy_similarity: float = _f(0.9, "label similarity at which two anchors are the same "
                                      "subgoal", lo=0.0, hi=1.0)
    kg_cluster_seed: int = _f(0, "seed of the Louvain clustering of the knowledge graph",
                              lo=0, hi=2**31 - 1)
    kg_cluster_resolution: float = _f(1.0, "Louvain resolution (higher: smaller clusters)",
                                      lo=0.01, hi=10.0)


@dataclass
class MemoryConfig:
    """The DovSG scene graph (runtime/memory)."""

    path: str = _f("", "file the scene graph is saved to and restored from ('' = memory only)")
    match_lambda: float = _f(0.5, "lambda of sim(): embedding weight against proximity",
                             lo=0.0, hi=1.0)
    match_epsilon: float = _f(0.5, "epsilon of sim(): distance counted as the same place",
                              lo=0.01, hi=5.0, unit="m")
    match_threshold: float = _f(0.9, "sim() at or above which a detection matches a node",
                                lo=0.0, hi=1.0)
    sigma: float = _f(1.0, "sigma of the spatial affinity rho", lo=0.01, hi=20.0, unit="m")
    ground_alpha: float = _f(0.6, "alpha of the grounding Score: label similarity weight",
                             lo=0.0, hi=1.0)
    on_top_radius: float = _f(0.45, "horizontal reach of an on-top-of relation",
                              lo=0.01, hi=5.0, unit="m")
    next_to_radius: float = _f(1.0, "distance within which objects are next-to",
                               lo=0.01, hi=10.0, unit="m")
    half_life_s: float = _f(600.0, "half-life of an unseen node's confidence (0 = never)",
                            lo=0.0, hi=1e7, unit="s")
    miss_factor: float = _f(0.6, "confidence kept when a node in view is not detected",
                            lo=0.0, hi=1.0)
    prune_confidence: float = _f(0.05, "nodes below this confidence are pruned",
                                 lo=0.0, hi=1.0)


@dataclass
class NavConfig:
    forward_step: float = _f(0.10, "forward primitive length", lo=0.01, hi=1.0, unit="m")
    rotate_step_deg: float = _f(90.0, "rotation primitive angle (a turn under 8 deg is below "
                                "what the drive can execute)", lo=8.0, hi=180.0, unit="deg")
    success_radius: float = _f(1.0, "episode succeeds within this distance of the goal",
                               lo=0.1, hi=5.0, unit="m")
    max_steps: int = _f(500, "primitive budget per episode", lo=1, hi=100000)
    max_time_s: float = _f(900.0, "time budget per episode", lo=1.0, hi=86400.0, unit="s")
    imu_tolerance_deg: float = _f(20.0, "largest gyro/command heading disagreement accepted",
                                  lo=1.0, hi=90.0, unit="deg")
    max_forward_m: float = _f(1.0, "longest forward primitive any robot accepts (sim and "
                              "hardware alike; the firmware's own 2 m limit is a backstop)",
                              lo=0.01, hi=2.0, unit="m")
    max_rotation_deg: float = _f(180.0, "largest rotation primitive any robot accepts (the "
                                 "firmware's own 360 deg limit is a backstop)",
                                 lo=8.0, hi=360.0, unit="deg")
    # Variants of the same loop (runtime/eval names them); defaults are GRIP-R full.
    relay_policy: str = _f("scored", "how relay anchors are chosen: scored (goal likelihood "
                           "near the anchor, confidence, reachability, path cost), "
                           "paper-chain (the paper's sum-of-w chain), random, none",
                           choices=("scored", "paper-chain", "random", "none"))
    explore_policy: str = _f("semantic", "frontier choice: semantic (path distance, "
                             "information gain, co-occurrence prior), nearest (nearest "
                             "frontier, no semantics), random-walk (collision-avoiding)",
                             choices=("semantic", "nearest", "random-walk"))
    use_kg: bool = _f(True, "use the co-occurrence knowledge graph (relays and the "
                      "frontier prior); off is the no-KG ablation")
    room_prior: bool = _f(False, "weigh unexplored floor by how likely the goal is in its "
                          "room given the labels seen there (runtime/nav/room_prior.py; "
                          "needs use_kg and the semantic explorer; off: measured no better "
                          "on val)")
    room_search: bool = _f(False, "cut the map into rooms at its doorways; in a room "
                           "whose seen labels argue against the goal (KG room lift) and "
                           "that the camera has mostly looked through, views wait like "
                           "leftovers (runtime/nav/rooms.py; needs use_kg and the "
                           "semantic explorer)")
    dynamic_replan: bool = _f(True, "re-plan relay chains as the scene graph changes (off: "
                              "the chain chosen at start is followed, GRIP-L)")
    look_step_deg: float = _f(90.0, "rotation step of look-around and turn-to-face (the "
                              "paper's 90 deg; finer steps cost more primitives per turn; at least the "
                              "drive's smallest turn, runtime/primitive_limits.py)",
                              lo=8.0, hi=180.0, unit="deg")
    blocked_mark_s: float = _f(300.0, "how long a bump / stall keeps its obstacle mark (the "
                               "LiDAR cannot see it; it may have been moved away)",
                               lo=0.0, hi=1e6, unit="s")


@dataclass
class IntrospectionConfig:
    enabled: bool = _f(False, "run failure introspection and plan repair")
    mode: str = _f("rules", "rules, or llm (falls back to rules on any error)",
                   choices=("rules", "llm"))
    endpoint: str = _f("", "OpenAI-compatible base URL, e.g. http://127.0.0.1:8000/v1")
    model: str = _f("", "model name sent to the endpoint")
    api_key_env: str = _f("GRIP_LLM_API_KEY", "environment variable holding the API key")
    timeout_s: float = _f(10.0, "LLM request timeout", lo=0.1, hi=300.0, unit="s")
    beta: float = _f(0.5, "FinalScore weight of LLMScore against w(o, o_g)", lo=0.0, hi=1.0)
    max_tokens: int = _f(400, "longest LLM answer requested", lo=16, hi=8192)
    json_mode: bool = _f(True, "ask for response_format json_object (turn off for servers "
                         "that reject it; the answer is validated either way)")
    temperature: float = _f(0.0, "LLM sampling temperature", lo=0.0, hi=2.0)
    prolonged_search_steps: int = _f(60, "primitives without progress that count as a "
                                     "prolonged search", lo=1, hi=100000)
    loop_revisits: int = _f(2, "revisits of the same anchor that count as an anchor loop",
                            lo=1, hi=100)
    unseen_views: int = _f(3, "views of an expected anchor's place without seeing it before "
                           "it counts as not found", lo=1, hi=1000)
    widen_factor: float = _f(1.5, "search radius multiplier of the widen-the-search repair",
                             lo=1.0, hi=10.0)


@dataclass
class ShellConfig:
    socket_path: str = _f("/run/grip/shell.sock", "Unix socket of the debug shell")
    enabled: bool = _f(True, "serve the debug shell")
    socket_group: str = _f("", "group owning the socket (mode 0660); '' = the service's "
                           "primary group")
    max_clients: int = _f(32, "shell clients served at once (more are refused)", lo=1, hi=256)
    max_line: int = _f(4096, "longest command line accepted", lo=64, hi=1048576, unit="bytes")
    tcp_port: int = _f(0, "also serve the shell on TCP 127.0.0.1:port (0 = no TCP; there is "
                       "no authentication on it)", lo=0, hi=65535)
    history_path: str = _f("~/.grip_shell_history", "interactive `grip shell` history file "
                           "('' = none)")


@dataclass
class ServiceConfig:
    """`grip run`: lifecycle, systemd watchdog, persistence, health bounds."""

    state_dir: str = _f("/var/lib/grip", "where the map, scene graph and goal are kept "
                        "($STATE_DIRECTORY from systemd wins)")
    persist_period_s: float = _f(30.0, "period of the state snapshot (and one at shutdown; "
                                 "0 = only at shutdown)", lo=0.0, hi=86400.0, unit="s")
    resume: str = _f("auto", "reload the saved state at start: auto (when the first scan "
                     "matches the saved map at its origin, i.e. the robot starts where the "
                     "saved map started), always, never",
                     choices=("auto", "always", "never"))
    resume_min_score: float = _f(0.5, "scan-match score against the saved map that counts "
                                 "as the same start pose (resume = auto)", lo=0.0, hi=1.0)
    watchdog_interval_s: float = _f(0.0, "WATCHDOG=1 period when systemd gives no "
                                    "WATCHDOG_USEC (0 = off; with it, half of WatchdogSec)",
                                    lo=0.0, hi=600.0, unit="s")
    health_period_s: float = _f(0.5, "health monitor period", lo=0.05, hi=60.0, unit="s")
    lidar_stale_s: float = _f(3.0, "no LiDAR scan for this long is unhealthy", lo=0.1,
                              hi=600.0, unit="s")
    camera_stale_s: float = _f(5.0, "no camera frame for this long is unhealthy", lo=0.1,
                               hi=600.0, unit="s")
    imu_stale_s: float = _f(2.0, "no IMU sample for this long is unhealthy (ignored when "
                            "the IMU is absent)", lo=0.1, hi=600.0, unit="s")
    loop_stall_s: float = _f(2.0, "an event loop late by this much is stuck", lo=0.05,
                             hi=600.0, unit="s")
    shutdown_timeout_s: float = _f(10.0, "longest a stop (motors, persist, close) may take "
                                   "before the process exits anyway", lo=1.0, hi=300.0,
                                   unit="s")
    trace_keep: int = _f(2000, "trace events kept in memory for `grip shell trace`",
                         lo=10, hi=1000000)


@dataclass
class LoggingConfig:
    level: str = _f("INFO", "root log level", choices=("DEBUG", "INFO", "WARNING", "ERROR"))
    color: str = _f("auto", "auto (only on a tty), always, never",
                    choices=("auto", "always", "never"))


@dataclass
class SimConfig:
    scene_seed: int = _f(0, "seed of the generated apartment (see drivers/sim splits)",
                         lo=0, hi=2**31 - 1)
    scene_path: str = _f("", "scene JSON file to load instead of generating one")
    noise: bool = _f(True, "simulate sensor and actuation noise")
    time_scale: float = _f(1.0, "HIL real-time factor (2.0 runs twice as fast). Every "
                           "link deadline shrinks with it: at 10 the firmware's 300 ms "
                           "watchdog is 30 ms of real time; above that primitives hit it "
                           "(BENCHMARKS.md)", lo=0.05, hi=10.0)
    # Simulated world models (drivers/sim/world.py, sim_robot.py).
    robot_height: float = _f(0.22, "robot body height: lower obstacles block it",
                             lo=0.05, hi=2.0, unit="m")
    forward_speed: float = _f(0.15, "cruise speed of a forward primitive", lo=0.01, hi=2.0,
                              unit="m/s")
    turn_rate_dps: float = _f(120.0, "cruise yaw rate of a rotation primitive", lo=5.0,
                              hi=720.0, unit="deg/s")
    forward_sigma: float = _f(0.003, "forward travel noise (1 sigma per primitive)",
                              lo=0.0, hi=0.1, unit="m")
    rotate_sigma_deg: float = _f(2.0, "rotation noise (1 sigma per 90 deg primitive)",
                                 lo=0.0, hi=30.0, unit="deg")
    slip_prob: float = _f(0.02, "chance a primitive slips (wheels turn, robot moves less)",
                          lo=0.0, hi=1.0)
    lidar_beams: int = _f(360, "samples per LiDAR revolution", lo=8, hi=8192)
    lidar_rate_hz: float = _f(5.5, "LiDAR revolutions per second", lo=0.5, hi=50.0, unit="Hz")
    lidar_range_sigma: float = _f(0.01, "LiDAR range noise as a fraction of range",
                                  lo=0.0, hi=0.2)
    lidar_dropout: float = _f(0.01, "chance a beam returns nothing on a good surface",
                              lo=0.0, hi=1.0)
    gyro_bias_dps: float = _f(0.5, "gyro bias magnitude per axis (drawn per world)",
                              lo=0.0, hi=20.0, unit="deg/s")
    gyro_noise_dps: float = _f(0.1, "gyro white noise per sample (1 sigma)", lo=0.0, hi=10.0,
                               unit="deg/s")
    accel_noise: float = _f(0.04, "accelerometer noise per sample (1 sigma)", lo=0.0,
                            hi=5.0, unit="m/s^2")
    mag_disturbance_ut: float = _f(15.0, "peak indoor magnetic disturbance near steel "
                                   "appliances", lo=0.0, hi=200.0, unit="uT")
    cam_miss_rate: float = _f(0.1, "chance a fully visible, well-sized object is missed",
                              lo=0.0, hi=1.0)
    cam_false_positive_rate: float = _f(0.05, "mean false-positive detections per frame",
                                        lo=0.0, hi=10.0)
    cam_confusion_rate: float = _f(0.05, "chance a detection carries a look-alike label",
                                   lo=0.0, hi=1.0)
    cam_far_miss: float = _f(0.3, "extra miss share at camera.max_range (grows with the "
                             "square of the distance)", lo=0.0, hi=1.0)
    cam_box_jitter: float = _f(0.03, "box edge noise as a fraction of the box size (1 sigma)",
                               lo=0.0, hi=0.5)
    cam_min_box_px: float = _f(10.0, "smallest box side the detector finds", lo=1.0,
                               hi=200.0, unit="px")
    cam_min_visible: float = _f(0.3, "least visible fraction of an object to detect it",
                                lo=0.0, hi=1.0)
    noise_preset: str = _f("realistic", "sensor and detector noise preset (drivers/sim/"
                           "noise.py): clean (no noise), realistic, harsh",
                           choices=("clean", "realistic", "harsh"))


@dataclass
class Settings:
    hardware: HardwareConfig = _section(HardwareConfig, "devices and their ports")
    robot: RobotConfig = _section(RobotConfig, "robot geometry")
    mapping: MappingConfig = _section(MappingConfig, "semantic occupancy grid")
    perception: PerceptionConfig = _section(PerceptionConfig, "detector")
    planning: PlanningConfig = _section(PlanningConfig, "planners and relay chains")
    memory: MemoryConfig = _section(MemoryConfig, "scene graph (DovSG)")
    nav: NavConfig = _section(NavConfig, "navigation loop and budgets")
    introspection: IntrospectionConfig = _section(IntrospectionConfig, "plan repair")
    shell: ShellConfig = _section(ShellConfig, "debug shell")
    service: ServiceConfig = _section(ServiceConfig, "the robot service (grip run)")
    logging: LoggingConfig = _section(LoggingConfig, "logging")
    sim: SimConfig = _section(SimConfig, "simulated apartment (backend sim, grip sim, eval)")


# --- loading and validation -----------------------------------------------------------

@dataclass(frozen=True)
class ConfigProblem:
    path: str
    value: Any
    expected: str

    def __str__(self) -> str:
        return "%s: got %s, expected %s" % (self.path or "<file>", _show(self.value),
                                            self.expected)


class ConfigError(ValueError):
    def __init__(self, problems: List[ConfigProblem], source: str = "") -> None:
        self.problems = problems
        head = "invalid config%s (%d problem%s)" % (
            " " + source if source else "", len(problems), "" if len(problems) == 1 else "s")
        super().__init__("\n".join([head] + ["  " + str(p) for p in problems]))


_MISSING = object()


_SHOW_MAX = 80  # a problem quotes at most this much of a bad value


def _show(value: Any) -> str:
    if value is _MISSING:
        return "nothing"
    if isinstance(value, dict):
        return "a table"
    if isinstance(value, int) and not isinstance(value, bool) and \
            abs(value) >= 10 ** 30:  # no 400-digit echo
        try:
            digits = len(str(abs(value)))
        except ValueError:  # a hex literal beyond int -> str's digit limit
            digits = int(abs(value).bit_length() * math.log10(2)) + 1
        return _LongInt(digits, value < 0).describe()
    text = repr(value)
    if len(text) > _SHOW_MAX:
        return "%s... (%d characters)" % (text[:_SHOW_MAX - 20], len(text))
    return text


class _LongInt:
    """An integer literal too long for Python to convert (sys.get_int_max_str_digits)."""

    def __init__(self, digits: int, negative: bool, literal: str = "") -> None:
        self.digits, self.negative, self.literal = digits, negative, literal

    def describe(self) -> str:
        return "%s integer of %d digits" % ("a negative" if self.negative else "an",
                                            self.digits)

    __repr__ = describe


def _type_name(tp: Any) -> str:
    origin = getattr(tp, "__origin__", None)
    if origin in (list, List):
        return "a list of %s" % _type_name(tp.__args__[0])
    return {int: "an integer", float: "a number", str: "a string", bool: "true or false"}.get(
        tp, getattr(tp, "__name__", str(tp)))


def _check_scalar(tp: Any, value: Any) -> bool:
    if tp is bool:
        return isinstance(value, bool)
    if tp is int:
        return isinstance(value, int) and not isinstance(value, bool)
    if tp is float:  # any integer is a number; _convert range-checks its float value
        return not isinstance(value, bool) and (
            isinstance(value, int) or (isinstance(value, float) and math.isfinite(value)))
    if tp is str:
        return isinstance(value, str)
    return False


def _convert(tp: Any, meta: Dict[str, Any], value: Any, path: str,
             problems: List[ConfigProblem]) -> Any:
    origin = getattr(tp, "__origin__", None)
    if origin is Union:  # Optional[X]
        inner = [a for a in tp.__args__ if a is not type(None)][0]
        return _convert(inner, meta, value, path, problems)
    lo, hi = meta.get("lo"), meta.get("hi")
    unit = (" " + meta["unit"]) if meta.get("unit") else ""
    in_range = "a value in [%g, %g]%s" % (lo, hi, unit) if lo is not None else \
        "a smaller number"
    if origin in (list, List):
        item_tp = tp.__args__[0]
        items = [_to_float(v) if item_tp is float and _check_scalar(float, v) else v
                 for v in value] if isinstance(value, list) else None
        if items is None or not all(v is not None and _check_scalar(item_tp, v) for v in items):
            problems.append(ConfigProblem(path, value, _type_name(tp)))
            return _MISSING
        return items
    if isinstance(value, _LongInt) and tp in (int, float):
        problems.append(ConfigProblem(path, value, in_range))
        return _MISSING
    if not _check_scalar(tp, value):
        problems.append(ConfigProblem(path, value, _type_name(tp)))
        return _MISSING
    if tp is float:
        as_float = _to_float(value)
        if as_float is None:  # an integer beyond the float range (1e308)
            problems.append(ConfigProblem(path, value, in_range))
            return _MISSING
        value = as_float
    choices = meta.get("choices")
    if choices is not None and value not in choices:
        problems.append(ConfigProblem(path, value, "one of " + ", ".join(repr(c) for c in choices)))
        return _MISSING
    if (lo is not None and value < lo) or (hi is not None and value > hi):
        problems.append(ConfigProblem(path, value, in_range))
        return _MISSING
    return value


def _to_float(value: Any) -> Optional[float]:
    """float(value), or None for an integer too large for a float."""
    try:
        return float(value)
    except OverflowError:
        return None


def _build(cls: type, data: Any, prefix: str, problems: List[ConfigProblem]) -> Any:
    if not isinstance(data, dict):
        problems.append(ConfigProblem(prefix, data, "a table [%s]" % prefix))
        return cls()
    hints = get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    for key in data:
        if key not in fields:
            path = prefix + "." + key if prefix else key
            problems.append(ConfigProblem(path, data[key], "no such key; known keys here: "
                                          + ", ".join(sorted(fields))))
    kwargs = {}
    for name, f in fields.items():
        if name not in data:
            continue
        path = prefix + "." + name if prefix else name
        tp = hints[name]
        if dataclasses.is_dataclass(tp):
            kwargs[name] = _build(tp, data[name], path, problems)
        else:
            value = _convert(tp, dict(f.metadata), data[name], path, problems)
            if value is not _MISSING:
                kwargs[name] = value
    return cls(**kwargs)


def _cross_checks(s: Settings, problems: List[ConfigProblem]) -> None:
    m = s.mapping
    if m.free_threshold >= m.occupied_threshold:
        problems.append(ConfigProblem("mapping.free_threshold", m.free_threshold,
                                      "less than mapping.occupied_threshold (%g)"
                                      % m.occupied_threshold))
    if m.inflation_radius < s.robot.radius:
        problems.append(ConfigProblem("mapping.inflation_radius", m.inflation_radius,
                                      "at least robot.radius (%g m)" % s.robot.radius))
    i = s.introspection
    if i.enabled and i.mode == "llm":
        if not i.endpoint:
            problems.append(ConfigProblem("introspection.endpoint", i.endpoint,
                                          "a URL when introspection.mode = 'llm'"))
        if not i.model:
            problems.append(ConfigProblem("introspection.model", i.model,
                                          "a model name when introspection.mode = 'llm'"))
    if s.hardware.lidar.range_min >= s.hardware.lidar.range_max:
        problems.append(ConfigProblem("hardware.lidar.range_min", s.hardware.lidar.range_min,
                                      "less than hardware.lidar.range_max"))
    _motion_checks(s, problems)


def _motion_checks(s: Settings, problems: List[ConfigProblem]) -> None:
    # The motor link: a heartbeat slower than the firmware's watchdog lets the watchdog
    # stop every move (0.5 s against 0.3 s aborted them all); half leaves room for one
    # late or lost heartbeat.
    hb = s.hardware.rp2040.heartbeat_s
    wd = _firmware_watchdog_s()
    if wd is not None and hb > wd / 2.0:
        problems.append(ConfigProblem(
            "hardware.rp2040.heartbeat_s", hb,
            "at most half the firmware watchdog, <= %g s (firmware/rp2040/fwconfig.py "
            "watchdog_ms = %g): slower heartbeats let the watchdog stop every move"
            % (wd / 2.0, wd * 1000.0)))
    n = s.nav
    if n.forward_step > n.max_forward_m:
        problems.append(ConfigProblem("nav.forward_step", n.forward_step,
                                      "at most nav.max_forward_m (%g m): every forward "
                                      "primitive would be refused" % n.max_forward_m))
    if n.rotate_step_deg > n.max_rotation_deg:
        problems.append(ConfigProblem("nav.rotate_step_deg", n.rotate_step_deg,
                                      "at most nav.max_rotation_deg (%g deg): every rotation "
                                      "would be refused" % n.max_rotation_deg))


_FW_WATCHDOG: List[Optional[float]] = []


def _firmware_watchdog_s() -> Optional[float]:
    """watchdog_ms of the firmware this runtime ships (firmware/rp2040/fwconfig.py) in s,
    or None when that file cannot be read (an installed runtime without the firmware)."""
    if not _FW_WATCHDOG:
        import runpy
        from runtime.paths import FIRMWARE_DIR
        try:
            ns = runpy.run_path(os.path.join(FIRMWARE_DIR, "fwconfig.py"))
            _FW_WATCHDOG.append(float(ns["DEFAULTS"]["watchdog_ms"]) / 1000.0)
        except (OSError, KeyError, TypeError, ValueError, SyntaxError):
            _FW_WATCHDOG.append(None)
    return _FW_WATCHDOG[0]


def field_spec(key: str) -> Tuple[Any, Dict[str, Any]]:
    """(type, metadata: doc, lo, hi, choices, unit) of a dotted key, e.g. "nav.max_steps"."""
    cls: Any = Settings
    parts = key.split(".")
    for i, part in enumerate(parts):
        fields = {f.name: f for f in dataclasses.fields(cls)} if dataclasses.is_dataclass(
            cls) else {}
        if part not in fields:
            raise KeyError("no config key %s" % key)
        tp = get_type_hints(cls)[part]
        if i == len(parts) - 1:
            return tp, dict(fields[part].metadata)
        cls = tp
    raise KeyError("no config key %r" % key)


def settings_from_dict(data: Dict[str, Any], source: str = "") -> Tuple[Settings,
                                                                         List[ConfigProblem]]:
    """Settings from a parsed TOML table, plus every problem found (empty when valid)."""
    problems: List[ConfigProblem] = []
    settings = _build(Settings, data, "", problems)
    if not problems:
        _cross_checks(settings, problems)
    return settings, problems


def parse_file(path: str) -> Tuple[Settings, List[ConfigProblem]]:
    """Read and validate a TOML file; unreadable or malformed files are one problem."""
    try:
        with open(path, "rb") as fh:
            text = fh.read().decode("utf-8")
    except FileNotFoundError:
        return Settings(), [ConfigProblem("", path, "an existing config file")]
    except OSError as exc:
        return Settings(), [ConfigProblem("", path, "a readable file (%s)" % exc.strerror)]
    except UnicodeDecodeError as exc:
        return Settings(), [ConfigProblem("", path, "valid TOML (%s)" % exc)]
    try:
        data = _parse_toml(text)
    except _toml.TOMLDecodeError as exc:
        return Settings(), [ConfigProblem("", path, "valid TOML (%s)" % exc)]
    except RecursionError:
        return Settings(), [ConfigProblem("", path, "valid TOML (arrays or tables nested "
                                          "too deeply)")]
    except ValueError as exc:  # a conversion the parser does not catch itself
        return Settings(), [ConfigProblem("", path, "valid TOML (%s)" % str(exc)[:200])]
    return settings_from_dict(data, path)


# An integer literal: not part of a word, a float (1.5, 1e5), a date or a bare key.
_INT_LITERAL = re.compile(r"(?<![\w.+-])([+-]?)([0-9](?:_?[0-9])*)(?![\w.:-])")
_LONG_INT_MARK = "__grip_long_integer_%d__"


def _parse_toml(text: str) -> Dict[str, Any]:
    """TOML -> dict. The parser lets Python's int() refuse literals longer than
    sys.get_int_max_str_digits() with a bare ValueError and no position; such literals
    come back as _LongInt values, so validation names their key like any bad value."""
    try:
        return _toml.loads(text)
    except _toml.TOMLDecodeError:
        raise
    except ValueError:
        limit = getattr(sys, "get_int_max_str_digits", lambda: 0)()
        if not limit:
            raise
        longs: List[_LongInt] = []

        def mark(m: "re.Match[str]") -> str:
            digits = len(m.group(2).replace("_", ""))
            if digits <= limit:
                return m.group(0)
            longs.append(_LongInt(digits, m.group(1) == "-", m.group(0)))
            return '"%s"' % (_LONG_INT_MARK % (len(longs) - 1))
        try:
            data = _toml.loads(_INT_LITERAL.sub(mark, text))
        except ValueError:  # the literal sat where a string cannot (inside a string...)
            raise ValueError("an integer literal longer than %d digits" % limit) from None
        return _unmark(data, longs)


def _unmark(value: Any, longs: List[_LongInt]) -> Any:
    if isinstance(value, dict):
        out = {}
        for k, v in value.items():
            key = _unmark(k, longs)  # a long digit-run bare key was quoted too: its text back
            out[key.literal if isinstance(key, _LongInt) else k] = _unmark(v, longs)
        return out
    if isinstance(value, list):
        return [_unmark(v, longs) for v in value]
    if isinstance(value, str) and value.startswith("__grip_long_integer_"):
        for i, long_int in enumerate(longs):
            if value == _LONG_INT_MARK % i:
                return long_int
    return value


def load_settings(path: Optional[str] = None) -> Settings:
    """The effective settings: defaults, overridden by `path` (or $GRIP_CONFIG) if given.

    Raises ConfigError listing every problem.
    """
    path = path or os.environ.get("GRIP_CONFIG")
    if not path:
        return Settings()
    settings, problems = parse_file(path)
    if problems:
        raise ConfigError(problems, path)
    return settings


# --- TOML output ----------------------------------------------------------------------

def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError("cannot write %r as TOML" % (v,))


def to_toml(obj: Any, with_docs: bool = False, prefix: str = "") -> str:
    """The settings as TOML; with_docs adds each key's doc, unit and allowed values."""
    lines: List[str] = []
    tables: List[Tuple[str, Any, str]] = []
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        if dataclasses.is_dataclass(value):
            tables.append((f.name, value, f.metadata.get("doc", "")))
            continue
        if with_docs:
            meta = f.metadata
            notes = []
            if meta.get("unit"):
                notes.append(meta["unit"])
            if meta.get("choices"):
                notes.append("one of " + ", ".join(_toml_value(c) for c in meta["choices"]))
            elif meta.get("lo") is not None:
                notes.append("%g .. %g" % (meta["lo"], meta["hi"]))
            lines.append("# %s%s" % (meta.get("doc", ""),
                                     " (" + "; ".join(notes) + ")" if notes else ""))
        lines.append("%s = %s" % (f.name, _toml_value(value)))
    out = "\n".join(lines)
    for name, value, doc in tables:
        full = prefix + "." + name if prefix else name
        header = ("# " + doc + "\n" if with_docs and doc else "") + "[%s]\n" % full
        body = to_toml(value, with_docs, full)
        out += ("\n\n" if out else "") + header + body
    return out.strip("\n") + ("\n" if not prefix else "")
