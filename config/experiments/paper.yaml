# The paper's experiment matrix at the paper's sizes (Sec. III-C, IV): ResNet50 / ViT (1024-d,
# 6 blocks) at 256 px, 100 epochs, Adam 2e-4, 5 evaluation passes, peaks 150 readings apart.
# 5 models x 3 training data x (3 splits + 4 occlusions under Random) = 105 runs. Not run.
#
# On GPUs, each process of torchrun takes every N-th run on its own GPU:
#   torchrun --nproc_per_node 8 -m dafoes_ros.cli.main experiment config/experiments/paper.yaml \
#     --out runs/paper --resume
#   dafoes experiment config/experiments/paper.yaml --out runs/paper --tables-only
# (--resume makes a restart after a failure skip the finished runs; the second command writes the
# tables once every process is done.) Several machines on a shared folder: --shard I/N each.
#
# DATA: the real datasets (DaFoEs 90 scenes, dVRK forceps 47 clips, paper Table I). The dVRK
# files do not record material or structure: give them per clip under metadata (clip name = N
# of labels_N.txt); the two dVRK phantoms are Limbs & Things and DragonSkin 10, double layer.
# The '*' entry below is a placeholder that gives every dVRK clip one material: replace it by the
# clips' own materials, or the Stiffness split has no dVRK test clip. Check that train_material
# names a material the DaFoEs folder names give (E_P_S_P_C: the first field).
seed: 0
sources:
  dafoes: {path: data/dafoes, train_material: E}
  dvrk:
    path: data/dvrk
    format: dvrk
    metadata: {'*': {structure: double, material: limbs_and_things}}
    train_material: limbs_and_things
matrix:
  models: [fc, cnn, vit, rcnn, rvit]
  data: [dvrk, dafoes, mixed]
  splits: [random, stiffness, structure]
  occlusions: [none, FS, RP, RQ, RC]
  occlusion_splits: [random]
evaluation: {passes: 5, peak_distance: 150, batch_size: 64, plots: true, rate_passes: 1000}
data:
  visual: {size: 256}
  augment: true
model: {}
train: {epochs: 100, batch_size: 32, num_workers: 8, device: auto}
