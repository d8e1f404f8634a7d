"""morph's diffusion priors: SD1.5, SD1.5 + LoRA, MVDream (diffusers), and the tiny test models."""

import logging


class _TorchvisionNotice(logging.Filter):
    """Drop transformers' "`CLIPImageProcessor` requires torchvision (not installed)" warnings.

    transformers 5 prints them whenever a pipeline module is imported without torchvision, i.e.
    on every run; the priors use only tokenizers and text encoders, never an image processor.
    """

    def filter(self, record: logging.LogRecord) -> bool:
        return "requires torchvision (not installed)" not in record.getMessage()


logging.getLogger("transformers.utils.import_utils").addFilter(_TorchvisionNotice())
