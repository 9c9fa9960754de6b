"""Request and response bodies of marker sets."""
from __future__ import annotations

from datetime import datetime
from typing import Annotated, Literal

from pydantic import BaseModel, Field, StringConstraints, model_validator

from service.schemas import Label, Name, Out, Text

MarkerLabel = Annotated[Label, StringConstraints(strip_whitespace=True)]
"""A label without leading or trailing spaces, as the file readers give a file's labels."""
Link = Annotated[list[MarkerLabel], Field(min_length=2, max_length=2, description="two labels")]


class MarkerSetCreate(BaseModel):
    """A new marker set: its labels, and optionally the vertical axis and stick-figure links."""

    name: Name
    labels: list[MarkerLabel] = Field(min_length=3, max_length=500)
    vertical_axis: Literal["x", "y", "z"] | None = Field(
        None, description="the lab's vertical axis; detected from the data when left out")
    links: list[Link] = Field(default_factory=list, max_length=2000,
                                             description="label pairs drawn as segments")
    description: Text = ""

    model_config = {"json_schema_extra": {"examples": [{
        "name": "running-42",
        "labels": ["LASI", "RASI", "LPSI", "RPSI", "LKNE", "RKNE"],
        "vertical_axis": "y",
        "links": [["LASI", "RASI"], ["LASI", "LKNE"]],
        "description": "Hamner 2013 running protocol",
    }]}}

    @model_validator(mode="after")
    def _consistent(self) -> MarkerSetCreate:
        if len(set(self.labels)) != len(self.labels):
            raise ValueError("labels must be unique")
        unknown = sorted({label for link in self.links for label in link} - set(self.labels))
        if unknown:
            raise ValueError(f"links name labels that are not in the set: {', '.join(unknown)}")
        return self


class MarkerSetOut(Out):
    id: int
    name: str
    labels: list[str]
    vertical_axis: Literal["x", "y", "z"] | None
    links: list[list[str]]
    description: str
    created_at: datetime
