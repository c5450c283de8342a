import os

import matplotlib

matplotlib.use("Agg")
os.environ.setdefault("HANDSON_LAB_HEADLESS", "1")
