# Simulated-rig phantom for config/experiments/cpu.yaml: DragonSkin 20, single layer (13 mm).
phantom: {base_material: dragonskin_20, top_material: '', positions: [1, 3, 5]}
operator: {duration_s: 6}
camera: {width: 160, height: 120}
