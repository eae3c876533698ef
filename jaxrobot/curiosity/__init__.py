"""Curiosity for RL-IAC (Craye, Filliat, Goudou, IROS 2016): online saliency learners, their error
metrics (F1, region error, overall error), the meta-learner's learning progress per region, and
intrinsic rewards for PPO (learning progress, count-based novelty, RND prediction error)."""
from .intrinsic import (RNDConfig, RNDState, learning_progress_reward, novelty_reward, novelty_update, rnd_error,
                        rnd_init, rnd_reward, rnd_update)
from .learners import LearnerConfig, LearnerState, learner_init, learner_learn, learner_predict, saliency_map
from .metrics import f1, frame_errors, overall_error
from .progress import MetaState, learning_progress, meta_init, meta_record, region_progress

__all__ = ["LearnerConfig", "LearnerState", "learner_init", "learner_learn", "learner_predict", "saliency_map",
           "f1", "frame_errors", "overall_error", "MetaState", "learning_progress", "meta_init", "meta_record",
           "region_progress", "learning_progress_reward", "novelty_reward", "novelty_update", "RNDConfig", "RNDState", "rnd_init", "rnd_error", "rnd_reward", "rnd_update"]
