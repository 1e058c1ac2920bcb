# dafoes experiment config/experiments/cpu.yaml --out runs/cpu [--resume]
#
# The paper's matrix (Table II, Figs. 4-6) sized for a 2-core CPU: the five models with small
# encoders (ResNet18 and a one-block ViT at 32 px), 1 epoch, 2 evaluation passes, 12 clips of
# 6 s (8 DaFoEs-side, 4 dVRK-side), 105 runs.
# MEASURED: the whole matrix (105 runs) took 7 min 17 s wall (11 min CPU) on the 2-core
# development VM, otherwise idle, on the data below (generated in about 1 min): far below the
# hour. More clips or epochs scale it about linearly; give passes: 5 for the paper's 5-pass
# figures (std 0: the models are deterministic in evaluation). With 1 epoch the models are
# barely trained: the tables show that the matrix runs, not the paper's claims.
#
# DATA. A dVRK-like second domain (PSM, its own state, grasping; issue 13 item 2) does not exist
# yet. Until it does, the two "datasets" are the simulated rig's two visual domains
# (`dafoes sim --domain dafoes` and `--domain dvrk_like`): the same robot (Elfin3), state,
# task (pushing) and materials, a different camera pose, field of view, light and colour. The
# 'dvrk' role below is that stand-in, read as DaFoEs-format scenes; cross-domain numbers measure
# a camera change, not the paper's change of robot. Generate it (from the repository root):
#
#   seed=0
#   for domain in dafoes dvrk_like; do
#     for phantom in ecoflex_single dragonskin_single ecoflex_double dragonskin_double; do
#       [ $domain = dvrk_like ] && [ ${phantom#*_} = single ] && continue  # dVRK: double layer only
#       dafoes sim --scene config/experiments/scenes/$phantom.yaml --domain $domain --clips 2 \
#         --seed $seed --out data/cpu/$domain/$phantom
#       seed=$((seed + 10))
#     done
#     mkdir -p data/cpu/$domain/scenes && mv data/cpu/$domain/*/scenes/* data/cpu/$domain/scenes/
#   done
#
# Materials in the scene folders: E (Ecoflex 00-30), D (DragonSkin 20), ED / DE (base + 3 mm
# top layer); structure S or D. Stiffness split: the material named by train_material trains,
# every other material of the source is tested. Structure split: double layer trains, single
# layer (DaFoEs side only, as in the paper) is tested.
seed: 0
sources:
  dafoes: {path: data/cpu/dafoes/scenes, name: dafoes, train_material: E}
  dvrk: {path: data/cpu/dvrk_like/scenes, format: dafoes, name: dvrk_like, train_material: ED}
matrix:
  models:
    fc: {}
    cnn: {resnet_depth: 18, feature_dim: 128}
    rcnn: {resnet_depth: 18, feature_dim: 128}
    vit: {vit_patch_size: 8, vit_dim: 64, vit_depth: 1, vit_heads: 2, vit_mlp_dim: 128, feature_dim: 128}
    rvit: {vit_patch_size: 8, vit_dim: 64, vit_depth: 1, vit_heads: 2, vit_mlp_dim: 128, feature_dim: 128}
  data: [dvrk, dafoes, mixed]
  splits: [random, stiffness, structure]
  occlusions: [none, FS, RP, RQ, RC]
  occlusion_splits: [random]   # the paper's design: occlusions under the Random split (105 runs)
evaluation: {passes: 2, peak_distance: 150, batch_size: 64, plots: false, rate_passes: 0}
data:
  visual: {size: 32}
  val_fraction: 0.1
model: {}
train: {epochs: 1, batch_size: 32, num_workers: 0, device: cpu}
