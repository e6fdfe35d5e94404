from lerobot_drail.policies.bc.configuration_bc import BCConfig

__all__ = ["BCConfig"]
