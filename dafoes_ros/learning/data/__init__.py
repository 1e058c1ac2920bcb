"""Learning data: readers, 54-element generalization, visual pipeline, augmentation, splits.

The contract with models, training and inference::

    from dafoes_ros.learning.data import DataConfig, SourceConfig, build_datasets

    config = DataConfig(sources=(SourceConfig('data/dafoes'), SourceConfig('data/dvrk', format='dvrk')),
                        split='random', window=5, augment=True, seed=0)
    train, val, test, stats = build_datasets(config)
    sample = train[0]    # {'image': uint8 [T,3,256,256] (absent with images=False),
                         #  'state': float32 [T,54], 'force': float32 [3] (last frame),
                         #  'meta': {'source', 'clip', 'frame', 'augmented'}}
    loader = make_loader(train, batch_size=32, sampler=train.sampler(), num_workers=2)
    train.set_epoch(epoch)      # new augmentation draws each epoch (before iterating the loader)
    images = normalize_images(batch['image'].to(device), config.visual)  # float32, per batch
    # (or ForceDataset(..., uint8_images=False): float32 samples, normalized in the workers)

    stats.to_dict() / DatasetStats.from_dict(...)   # into / out of checkpoints (plain floats)
    config.visual.to_dict() / VisualConfig.from_dict(...)

Live inference, the same preprocessing one item at a time::

    image = preprocess_image(rgb_uint8_hwc, visual)           # tensor [3,256,256]
    stream = StateStream(); s54 = stream.push(stamp_ns, s26)  # velocities by finite differences
    state = stats.normalize_state(s54)
"""

from dafoes_ros.learning.data.augment import AugmentConfig
from dafoes_ros.learning.data.builder import DataSplits, build_datasets, load_clips, source_name, split_record
from dafoes_ros.learning.data.cache import CachedFrames, cache_clip
from dafoes_ros.learning.data.clip import BadInputError, Clip
from dafoes_ros.learning.data.config import DataConfig, SourceConfig
from dafoes_ros.learning.data.dataset import ForceDataset, SourceInfo, clip_windows
from dafoes_ros.learning.data.generalize import StateStream, generalize
from dafoes_ros.learning.data.ik import PinocchioSolver, Solver, pinocchio_solver
from dafoes_ros.learning.data.layout import (
    DAFOES_TO_STATE,
    FINE_GROUPS,
    PAPER_GROUPS,
    STATE_SIZE,
    occlusion_indices,
)
from dafoes_ros.learning.data.loader import make_loader
from dafoes_ros.learning.data.readers import ReaderOptions, read_dafoes_scene, read_dvrk_clip
from dafoes_ros.learning.data.splits import split_clips
from dafoes_ros.learning.data.stats import DatasetStats
from dafoes_ros.learning.data.visual import VisualConfig, normalize_images, preprocess_image, project_point

__all__ = [
    'DAFOES_TO_STATE',
    'FINE_GROUPS',
    'PAPER_GROUPS',
    'STATE_SIZE',
    'AugmentConfig',
    'BadInputError',
    'CachedFrames',
    'Clip',
    'DataConfig',
    'DataSplits',
    'DatasetStats',
    'ForceDataset',
    'PinocchioSolver',
    'ReaderOptions',
    'Solver',
    'SourceConfig',
    'SourceInfo',
    'StateStream',
    'VisualConfig',
    'build_datasets',
    'cache_clip',
    'clip_windows',
    'generalize',
    'load_clips',
    'make_loader',
    'normalize_images',
    'occlusion_indices',
    'pinocchio_solver',
    'preprocess_image',
    'project_point',
    'read_dafoes_scene',
    'read_dvrk_clip',
    'source_name',
    'split_clips',
    'split_record',
]
