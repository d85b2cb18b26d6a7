"""ftf_mj: fault-tolerant formation tracking (Feng & Hu) as a MuJoCo benchmark."""

__version__ = "0.1.0"
