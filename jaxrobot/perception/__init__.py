"""Perception: connected components of binary images, the detector (exact and geometric), spectral
saliency and bright regions, the obstacle map, depth segmentation (RL-IAC), per-pixel RGB features,
the colour-distribution detector and horizontal surfaces, box proposals with SCscore (RL-IAC) and the
recognition stand-in. Every function works on batches of images under jit / vmap."""
from .components import component_boxes, component_reduce, label_components
from .colour import ColourDetections, back_project, colour_histogram, colour_model, detect_colour
from .detector import box_from_labels, box_iou, detect, detect_geometric
from .features import NUM_FEATURES, box_mean, rgb_features, rgb_to_lab
from .saliency import (BrightRegions, bright_regions, mean_intensity, obstacle_map, opponent_channels,
                       saliency, salient_regions)
from .segmentation import (INVALID, NOT_SALIENT, SALIENT, UNDETERMINED, SegConfig, Segmentation,
                           segment_depth)
from .segmentation import backproject as backproject_depth
from .surfaces import Surfaces, backproject, horizontal_surfaces
from .proposals import (box_iou_matrix, candidate_boxes, detection_rate, edge_map, edge_proposals, edge_scores,
                        gt_boxes, rank_proposals, sc_score, segboxes_xyxy, top_proposals)
from .recognition import Recognition, RecognitionConfig, classify

__all__ = ["label_components", "component_boxes", "component_reduce", "detect", "detect_geometric", "box_from_labels",
           "box_iou", "saliency", "salient_regions", "bright_regions", "BrightRegions", "obstacle_map",
           "opponent_channels", "mean_intensity", "backproject", "backproject_depth", "horizontal_surfaces", "Surfaces",
           "colour_histogram", "colour_model", "back_project", "detect_colour", "ColourDetections", "segment_depth",
           "SegConfig", "Segmentation", "INVALID", "NOT_SALIENT", "SALIENT", "UNDETERMINED", "rgb_features",
           "rgb_to_lab", "box_mean", "NUM_FEATURES", "sc_score", "segboxes_xyxy", "edge_map", "candidate_boxes",
           "edge_scores", "top_proposals", "edge_proposals", "rank_proposals", "gt_boxes", "box_iou_matrix",
           "detection_rate", "classify", "Recognition", "RecognitionConfig"]
