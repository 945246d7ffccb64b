; hall h -- room a -- room b (locked, red key lies in room a); a broken blue key and
; unrelated rooms c, d are distractors.  Known plan in plan.txt (4 steps).
(define (problem doors1)
  (:domain doors)
  (:objects h - hall a b c d - room red blue - key)
  (:init (at h) (link h a) (link a h) (link a b) (link b a) (link h c) (link c h) (link c d) (link d c)
         (locked a b) (locked b a) (fits red a b) (fits red b a) (key-at red a)
         (key-at blue h) (broken blue) (fits blue h c) (key-at master d))
  (:goal (and (at b) (not (locked a b))))
)
