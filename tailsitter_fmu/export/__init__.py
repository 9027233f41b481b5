"""The TailSitter FMU of a user's vehicle without a compiler (docs/export.md): ``export_fmu``."""

from .fmu import ExportError, Exported, export_fmu, rewrite_model_description, vehicle_values
from .start_values import StartValuesError, read_start_values, start_values_file

__all__ = ["ExportError", "Exported", "StartValuesError", "export_fmu", "read_start_values",
           "rewrite_model_description", "start_values_file", "vehicle_values"]
