"""Request and response bodies of API keys."""
from __future__ import annotations

from datetime import datetime
from typing import Literal

from pydantic import BaseModel, Field

from service.schemas import Name, Out

Role = Literal["admin", "operator", "reader"]


class KeyCreate(BaseModel):
    name: Name = Field(description="who or what uses the key")
    role: Role

    model_config = {"json_schema_extra": {"examples": [{"name": "lab PC 2", "role": "operator"}]}}


class KeyOut(Out):
    id: int
    name: str
    role: Role
    prefix: str = Field(description="the key's first characters, to recognise it")
    created_at: datetime
    revoked_at: datetime | None


class NewKeyOut(KeyOut):
    key: str = Field(description="the secret; shown this once only")
