%YAML:1.
----~-
m
m