# Simulated-rig phantom for config/experiments/cpu.yaml: DragonSkin 20 under a 3 mm Ecoflex 00-30 layer.
phantom: {base_material: dragonskin_20, top_material: ecoflex_00_30, positions: [1, 3, 5]}
operator: {duration_s: 6}
camera: {width: 160, height: 120}
