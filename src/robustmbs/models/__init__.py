"""Ready models: the quarter car (closed-form answers) and the reference vehicle, each also as a
packaged model file (:func:`model_file`, for :func:`robustmbs.multibody.load_model`)."""

from robustmbs.models._files import MODEL_FILES, model_file
from robustmbs.models._quarter_car import QuarterCar, quarter_car, quarter_car_frf
from robustmbs.models._vehicle import WHEELS, ReferenceVehicle, reference_vehicle

__all__ = ["MODEL_FILES", "WHEELS", "QuarterCar", "ReferenceVehicle", "model_file", "quarter_car",
           "quarter_car_frf", "reference_vehicle"]
