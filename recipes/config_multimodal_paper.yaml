# The paper's "TD3 multimodal" setting, for a GPU machine:
#   python recipes/td3_multimodal.py --config-name config_multimodal_paper [key=value ...]
# config_multimodal.yaml with paper.yaml's grid, budget and TD3 settings.
defaults:
  - config_multimodal
  - paper
  - _self_
