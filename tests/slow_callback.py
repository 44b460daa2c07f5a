"""A callback for the kill-and-resume test: it slows every step after the first epoch so that a
SIGKILL lands mid-run; it changes no state (imported by class path from the LightningCLI)."""
import time

import lightning as L


class SlowSecondEpoch(L.Callback):
    def on_train_batch_start(self, trainer, module, batch, idx):
        if trainer.current_epoch >= 1:
            time.sleep(0.5)
