# Simulated-rig phantom for config/experiments/cpu.yaml: Ecoflex 00-30 under a 3 mm DragonSkin 20 layer.
phantom: {base_material: ecoflex_00_30, top_material: dragonskin_20, positions: [1, 3, 5]}
operator: {duration_s: 6}
camera: {width: 160, height: 120}
