"""Curiosity for RL-IAC (Craye, Filliat, Goudou, IROS 2016): online saliency learners, their error
metrics (F1, region error, overall error) and the meta-learner's learning progress per region."""
from .learners import LearnerConfig, LearnerState, learner_init, learner_learn, learner_predict, saliency_map
from .metrics import f1, frame_errors, overall_error
from .progress import MetaState, learning_progress, meta_init, meta_record, region_progress

__all__ = ["LearnerConfig", "LearnerState", "learner_init", "learner_learn", "learner_predict", "saliency_map",
           "f1", "frame_errors", "overall_error", "MetaState", "learning_progress", "meta_init", "meta_record",
           "region_progress"]
