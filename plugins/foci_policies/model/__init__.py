"""The interaction model: point-cloud and text encoders, fusion, and goal heads (torch).

Library API (the pipeline and `foci train` call these):

    from foci_policies.model.training import train, train_interactions
    from foci_policies.model.inference import load
    path = train(samples, model_cfg, train_cfg, out_dir, progress=callback, resume=True)
    paths = train_interactions(samples, model_cfg, train_cfg, out_dir)  # {"GOI": .../goi/model.pt, ...}
    predictor = load(path)
    traj = predictor.predict(source_cloud, target_cloud, instruction, samples=K)  # Pose (K, n)

`model_cfg` / `train_cfg` are `foci_policies.model.config.ModelConfig` / `TrainingConfig` or plain
mappings (recipe sections); parts are chosen by registry name (`pointnet2`, `masked-pointnet`;
`minilm`, `hash`, `clip`; `gmm`, `one-stage`).
"""
