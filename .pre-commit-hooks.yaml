# pre-commit hooks of this repository (https://pre-commit.com); see docs/RULES_IN_CI.md.
#
# validate-rules: `llmflax rules validate` on the rule files a commit touches (every JSON file in a
# folder named rules/, but not the generation reports that `llmflax rules generate` writes next to
# an artifact). Check them against your domain with
#     args: [--domain, path/to/domain.pddl]
# and narrow or widen the files with `files:` / `exclude:` in your .pre-commit-config.yaml.
- id: validate-rules
  name: validate LLM-Flax rule files
  description: check rule artifacts and plain Flax rule files (format; with --domain, predicates and fingerprint)
  entry: llmflax rules validate
  language: python
  files: (^|/)rules/.*\.json$
  exclude: \.report\.json$
  pass_filenames: true
