"""Curiosity for RL-IAC (Craye, Filliat, Goudou, IROS 2016): online saliency learners, their error
metrics (F1, region error, overall error), the meta-learner's learning progress per region, and
intrinsic rewards for PPO (learning progress, count-based novelty, random-network-distillation prediction error `distill_*`)."""
from .intrinsic import (DistillConfig, DistillState, learning_progress_reward, novelty_reward, novelty_update, distill_error,
                        distill_init, distill_reward, distill_update)
from .learners import LearnerConfig, LearnerState, learner_init, learner_learn, learner_predict, saliency_map
from .metrics import f1, frame_errors, overall_error
from .progress import MetaState, learning_progress, meta_init, meta_record, region_progress

__all__ = ["LearnerConfig", "LearnerState", "learner_init", "learner_learn", "learner_predict", "saliency_map",
           "f1", "frame_errors", "overall_error", "MetaState", "learning_progress", "meta_init", "meta_record",
           "region_progress", "learning_progress_reward", "novelty_reward", "novelty_update", "DistillConfig", "DistillState", "distill_init", "distill_error", "distill_reward", "distill_update"]
