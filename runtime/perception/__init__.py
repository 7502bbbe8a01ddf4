"""Perception: ONNX YOLOv8 detection, RGB-LiDAR target localisation, label vocabulary.

    letterbox.py    letterbox() / unletterbox_boxes(): network input <-> image pixels
    postprocess.py  decode() of the YOLOv8 output tensor and class-aware nms()
    detector.py     Detector: onnxruntime session, provider choice, model checks
    camera.py       pinhole camera with extrinsics: pixel -> ray in the robot frame
    localise.py     localise(): box + LiDAR scan + pose -> ObjectObservation (world centre)
    object_sizes.py object sizes shared with the simulator; the localiser's size priors
    vocabulary.py   Vocabulary: instruction -> detector label (a ResolvedLabel saying
                    exact / synonym / fuzzy), label similarity
    pipeline.py     PerceptionPipeline: a Frame (+ scan, pose) -> detections, observations
                    (one confidence gate for detector and simulator detections)

Submodules are imported on use: the detector pulls in onnxruntime, which the rest of the
core (and the tests of the vocabulary) do not need.
"""
